"""Image message buffers: layouts worked by hand, and every way a message can be malformed."""

import numpy as np
import pytest

from mapval_ros.image_messages.rosimage import ImageEncodingError, array_to_image, image_to_array, to_rgb


def test_mono8_with_row_padding_is_read_without_the_padding():
    # 3x2 image, step 4: each row has one padding byte (value 99).
    data = bytes([1, 2, 3, 99, 4, 5, 6, 99])
    pixels = image_to_array(2, 3, "mono8", 0, 4, data)
    np.testing.assert_array_equal(pixels, [[1, 2, 3], [4, 5, 6]])


def test_rgb_round_trip_and_channel_orders():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    fields = array_to_image(rgb, "rgb8")
    assert (fields.height, fields.width, fields.step, len(fields.data)) == (2, 3, 9, 18)
    back = image_to_array(fields.height, fields.width, fields.encoding, fields.is_bigendian, fields.step, fields.data)
    np.testing.assert_array_equal(back, rgb)
    np.testing.assert_array_equal(to_rgb(rgb[:, :, ::-1], "bgr8"), rgb)
    bgra = np.dstack([rgb[:, :, ::-1], np.full((2, 3), 255, np.uint8)])
    np.testing.assert_array_equal(to_rgb(bgra, "bgra8"), rgb)


def test_mono16_big_endian():
    data = bytes([0x01, 0x02, 0x03, 0x04])  # two pixels, big-endian: 0x0102, 0x0304
    pixels = image_to_array(1, 2, "mono16", 1, 4, data)
    assert pixels.tolist() == [[0x0102, 0x0304]]


@pytest.mark.parametrize(
    "height, width, encoding, step, size, message",
    [
        (2, 3, "yuv422", 6, 12, "unsupported"),
        (0, 3, "mono8", 3, 0, "empty"),
        (2, 3, "mono8", 2, 4, "smaller than width"),
        (2, 3, "mono8", 3, 5, "expected step"),
        (2, 3, "rgb8", 9, 17, "expected step"),
        (1, 1, "mono16", 3, 3, "multiple"),
    ],
)
def test_malformed_messages_raise_with_the_reason(height, width, encoding, step, size, message):
    with pytest.raises(ImageEncodingError, match=message):
        image_to_array(height, width, encoding, 0, step, bytes(size))


def test_array_that_does_not_fit_the_encoding():
    with pytest.raises(ImageEncodingError):
        array_to_image(np.zeros((2, 2), np.uint8), "rgb8")
