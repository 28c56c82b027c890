"""CompressedImage decoding as compressed_image_transport writes the messages: format strings, real PNG bytes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mapval_ros.image_messages.compressed_image import PNG_RGB8_FORMAT, compressed_to_rgb
from mapval_ros.image_messages.rosimage import ImageEncodingError

RGB = np.random.default_rng(4).integers(0, 256, (48, 64, 3), dtype=np.uint8)


def png_of(rgb: np.ndarray) -> bytes:
    """A standard PNG file of an RGB image (OpenCV writes from BGR)."""
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    assert ok
    return data.tobytes()


def test_a_real_cityscapes_png_unchanged_decodes_to_its_rgb_pixels(cityscapes_dir) -> None:
    path = cityscapes_dir / "leftImg8bit" / "aachen_000001_000019_leftImg8bit.png"
    rgb = compressed_to_rgb(PNG_RGB8_FORMAT, path.read_bytes())
    assert rgb.shape == (1024, 2048, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1])


@pytest.mark.parametrize("fmt", [PNG_RGB8_FORMAT, "bgr8; png compressed bgr8", "png", "PNG"])
def test_png_formats_of_colour_images(fmt: str) -> None:
    np.testing.assert_array_equal(compressed_to_rgb(fmt, png_of(RGB)), RGB)


def test_jpeg_and_the_bare_codec_of_older_publishers() -> None:
    ok, jpeg = cv2.imencode(".jpg", np.full((32, 32, 3), (30, 60, 200), np.uint8)[:, :, ::-1])  # RGB (30, 60, 200)
    for fmt in ("rgb8; jpeg compressed bgr8", "jpeg", "jpg"):
        rgb = compressed_to_rgb(fmt, jpeg.tobytes())
        assert np.abs(rgb.reshape(-1, 3).mean(axis=0) - (30, 60, 200)).max() < 3


def test_a_file_compressed_without_the_bgr_conversion_is_swapped_back() -> None:
    ok, data = cv2.imencode(".png", RGB)  # RGB pixels stored as if they were BGR: format says "compressed rgb8"
    np.testing.assert_array_equal(compressed_to_rgb("rgb8; png compressed rgb8", data.tobytes()), RGB)


def test_mono_png_becomes_grey_rgb() -> None:
    grey = RGB[:, :, 0]
    ok, data = cv2.imencode(".png", grey)
    rgb = compressed_to_rgb("mono8; png compressed ", data.tobytes())
    np.testing.assert_array_equal(rgb, np.repeat(grey[:, :, None], 3, axis=2))


@pytest.mark.parametrize(
    "fmt, data, reason",
    [
        ("16UC1; compressedDepth png", b"\x89PNG", "unsupported CompressedImage format '16UC1; compressedDepth png'"),
        ("theora", b"\x00", "unsupported CompressedImage format 'theora'"),
        (PNG_RGB8_FORMAT, b"not a png at all", "CompressedImage data (16 bytes) is not a readable png file"),
        (PNG_RGB8_FORMAT, b"", "CompressedImage data (0 bytes) is not a readable png file"),
    ],
)
def test_what_cannot_be_decoded_says_why(fmt: str, data: bytes, reason: str) -> None:
    with pytest.raises(ImageEncodingError, match=reason.replace("(", r"\(").replace(")", r"\)")):
        compressed_to_rgb(fmt, data)
