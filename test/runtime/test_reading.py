"""Reading segmentation messages, as the node and validate --bag do: 8- and 16-bit labels, PNG, refusals."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from mapval_ros.errors import MapvalError
from mapval_ros.image_messages.rosimage import array_to_image
from mapval_ros.runtime.reading import segmentation_labels


def image(array: np.ndarray, encoding: str) -> SimpleNamespace:
    return SimpleNamespace(**vars(array_to_image(array, encoding)))


LABELS = np.array([[7, 8, 0, 26], [24, 7, 7, 255]], dtype=np.uint8)  # road, sidewalk, unlabeled, car, person, plate


def test_mono16_labels_are_read_as_their_8_bit_values_and_values_above_255_are_no_label() -> None:
    wide = LABELS.astype(np.uint16)
    assert segmentation_labels(image(wide, "mono16"), "labelIds")[0].tolist() == LABELS.tolist()
    wide[0, 0], wide[1, 2] = 263, 7 + 256  # 263 is not road 7 wrapped around: no label
    labels, unknown = segmentation_labels(image(wide, "16UC1"), "labelIds")
    assert unknown == 2 and labels[0, 0] == 0 and labels[1, 2] == 0 and labels[1, 3] == 255
    train = np.array([[0, 1, 255, 300]], dtype=np.uint16)  # road, sidewalk, ignore, none
    labels, unknown = segmentation_labels(image(train, "mono16"), "trainIds")
    assert labels.tolist() == [[7, 8, 0, 0]] and unknown == 1


def test_png_compressed_labels_read_as_the_raw_image_and_jpeg_is_refused() -> None:
    _, png = cv2.imencode(".png", LABELS)
    compressed = SimpleNamespace(format="mono8; png compressed mono8", data=png.reshape(-1))
    assert segmentation_labels(compressed, "labelIds")[0].tolist() == LABELS.tolist()
    _, jpeg = cv2.imencode(".jpg", LABELS)
    with pytest.raises(MapvalError, match="is not PNG: only PNG keeps label values"):
        segmentation_labels(SimpleNamespace(format="jpeg", data=jpeg.reshape(-1)), "labelIds")
    with pytest.raises(MapvalError, match="is not a readable png file"):
        segmentation_labels(SimpleNamespace(format="png", data=np.zeros(11, np.uint8)), "labelIds")
    colour = cv2.imencode(".png", np.zeros((2, 2, 3), np.uint8))[1].reshape(-1)
    with pytest.raises(MapvalError, match="image encoding 'bgr8' does not carry label_encoding 'labelIds'"):
        segmentation_labels(SimpleNamespace(format="png", data=colour), "labelIds")
