"""The read-ahead: messages in their order, PNG segmentations decoded to an ``Image``'s fields with their header,
what does not decode passed on, the source's error raised where it is read, no thread left behind."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import pytest

from mapval_ros.bag.read_ahead import read_ahead
from mapval_ros.image_messages.rosimage import ImageFields, image_to_array

SEG = "/segmentation/prediction"


def png_message(labels: np.ndarray, index: int) -> SimpleNamespace:
    header = SimpleNamespace(stamp=SimpleNamespace(sec=index, nanosec=0), frame_id="camera_optical")
    return SimpleNamespace(header=header, format="mono8; png compressed mono8", data=cv2.imencode(".png", labels)[1])


def drive(count: int) -> tuple[list[tuple[str, int, Any]], list[np.ndarray]]:
    rng = np.random.default_rng(3)
    labels = [rng.integers(0, 34, (64 + 8 * (i % 5), 128), dtype=np.uint8) for i in range(count)]
    messages: list[tuple[str, int, Any]] = []
    for i, image in enumerate(labels):
        messages.append(("/gps/fix", 2 * i, SimpleNamespace(index=i)))
        messages.append((SEG, 2 * i + 1, png_message(image, i)))
    return messages, labels


def test_messages_keep_their_order_and_pngs_come_decoded_with_their_header() -> None:
    messages, labels = drive(40)
    out = list(read_ahead(iter(messages), SEG, depth=4))
    assert [(topic, ns) for topic, ns, _ in out] == [(topic, ns) for topic, ns, _ in messages]
    decoded = [msg for topic, _, msg in out if topic == SEG]
    assert all(isinstance(msg, ImageFields) and msg.encoding == "mono8" for msg in decoded)
    assert [msg.header.stamp.sec for msg in decoded] == list(range(40))
    for msg, image in zip(decoded, labels, strict=True):
        pixels = image_to_array(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)
        np.testing.assert_array_equal(pixels, image)
    assert [msg.index for topic, _, msg in out if topic != SEG] == list(range(40))


def test_a_png_that_does_not_decode_and_other_topics_pngs_are_passed_on_as_they_are() -> None:
    broken = SimpleNamespace(header=None, format="mono8; png compressed mono8", data=np.zeros(10, np.uint8))
    jpeg = SimpleNamespace(header=None, format="jpeg", data=np.zeros(10, np.uint8))
    camera = png_message(np.zeros((4, 4), np.uint8), 0)
    messages = [(SEG, 0, broken), (SEG, 1, jpeg), ("/camera/image_raw/compressed", 2, camera)]
    assert [msg for _, _, msg in read_ahead(iter(messages), SEG)] == [broken, jpeg, camera]


def test_the_sources_error_comes_after_the_messages_before_it() -> None:
    messages, _ = drive(3)

    def source() -> Iterator[tuple[str, int, Any]]:
        yield from messages
        raise OSError("disk gone")

    seen = []
    with pytest.raises(OSError, match="disk gone"):
        for item in read_ahead(source(), SEG):
            seen.append(item[1])
    assert seen == [ns for _, ns, _ in messages]


def test_stopping_early_leaves_no_thread() -> None:
    messages, _ = drive(60)
    ahead = read_ahead(iter(messages), SEG, depth=2)
    next(ahead)
    ahead.close()
    names = [thread.name for thread in threading.enumerate()]
    assert not [name for name in names if name.startswith(("mapval-read-ahead", "mapval-decode"))], names
