"""The Cityscapes label table, its decoders to ``labelIds``, and the label sets the metrics use.

Everything downstream works on ``labelIds`` (uint8, 0–33) because that is the
one encoding that keeps every class the ground truth distinguishes (``trainIds``
merges ego vehicle, border, static, ground, ... into 255). License plate has id
−1 in cityscapesScripts; in a uint8 image it would be 255, so the lookup tables
below are 256 long and index 255 is the license plate.

The label sets are boolean tables indexed by label id, so a whole image is
classified with one ``table[image]`` (or ``cv2.LUT``).

OpenCV is imported by the two decoders that use it, not here: the command line
reads the encodings and occluder sets from this module to build its parser.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, DatasetError


class Label(NamedTuple):
    """One row of cityscapesScripts' ``helpers/labels.py`` (same fields, snake_case)."""

    name: str
    id: int
    train_id: int
    category: str
    cat_id: int
    has_instances: bool
    ignore_in_eval: bool
    color: tuple[int, int, int]


LABELS: tuple[Label, ...] = (
    Label("unlabeled", 0, 255, "void", 0, False, True, (0, 0, 0)),
    Label("ego vehicle", 1, 255, "void", 0, False, True, (0, 0, 0)),
    Label("rectification border", 2, 255, "void", 0, False, True, (0, 0, 0)),
    Label("out of roi", 3, 255, "void", 0, False, True, (0, 0, 0)),
    Label("static", 4, 255, "void", 0, False, True, (0, 0, 0)),
    Label("dynamic", 5, 255, "void", 0, False, True, (111, 74, 0)),
    Label("ground", 6, 255, "void", 0, False, True, (81, 0, 81)),
    Label("road", 7, 0, "flat", 1, False, False, (128, 64, 128)),
    Label("sidewalk", 8, 1, "flat", 1, False, False, (244, 35, 232)),
    Label("parking", 9, 255, "flat", 1, False, True, (250, 170, 160)),
    Label("rail track", 10, 255, "flat", 1, False, True, (230, 150, 140)),
    Label("building", 11, 2, "construction", 2, False, False, (70, 70, 70)),
    Label("wall", 12, 3, "construction", 2, False, False, (102, 102, 156)),
    Label("fence", 13, 4, "construction", 2, False, False, (190, 153, 153)),
    Label("guard rail", 14, 255, "construction", 2, False, True, (180, 165, 180)),
    Label("bridge", 15, 255, "construction", 2, False, True, (150, 100, 100)),
    Label("tunnel", 16, 255, "construction", 2, False, True, (150, 120, 90)),
    Label("pole", 17, 5, "object", 3, False, False, (153, 153, 153)),
    Label("polegroup", 18, 255, "object", 3, False, True, (153, 153, 153)),
    Label("traffic light", 19, 6, "object", 3, False, False, (250, 170, 30)),
    Label("traffic sign", 20, 7, "object", 3, False, False, (220, 220, 0)),
    Label("vegetation", 21, 8, "nature", 4, False, False, (107, 142, 35)),
    Label("terrain", 22, 9, "nature", 4, False, False, (152, 251, 152)),
    Label("sky", 23, 10, "sky", 5, False, False, (70, 130, 180)),
    Label("person", 24, 11, "human", 6, True, False, (220, 20, 60)),
    Label("rider", 25, 12, "human", 6, True, False, (255, 0, 0)),
    Label("car", 26, 13, "vehicle", 7, True, False, (0, 0, 142)),
    Label("truck", 27, 14, "vehicle", 7, True, False, (0, 0, 70)),
    Label("bus", 28, 15, "vehicle", 7, True, False, (0, 60, 100)),
    Label("caravan", 29, 255, "vehicle", 7, True, True, (0, 0, 90)),
    Label("trailer", 30, 255, "vehicle", 7, True, True, (0, 0, 110)),
    Label("train", 31, 16, "vehicle", 7, True, False, (0, 80, 100)),
    Label("motorcycle", 32, 17, "vehicle", 7, True, False, (0, 0, 230)),
    Label("bicycle", 33, 18, "vehicle", 7, True, False, (119, 11, 32)),
    Label("license plate", -1, -1, "vehicle", 7, False, True, (0, 0, 142)),
)

#: Label id by Cityscapes name: code names a label (``NAME_TO_ID["car"]``), never its number.
NAME_TO_ID: dict[str, int] = {label.name: label.id for label in LABELS}
UNLABELED = NAME_TO_ID["unlabeled"]
EGO_VEHICLE = NAME_TO_ID["ego vehicle"]
ROAD = NAME_TO_ID["road"]
#: How license plate (id −1) appears in a uint8 labelIds image.
LICENSE_PLATE_U8 = 255
#: The encodings a label image can have, on disk or in a message (the ``--label-encoding`` and
#: ``label_encoding`` choices).
LABEL_ENCODINGS = ("labelIds", "trainIds", "color")
#: What :func:`decode_labels` reads: those, and colour in OpenCV's BGR channel order.
ENCODINGS = LABEL_ENCODINGS + ("color_bgr",)


def _u8(label_id: int) -> int:
    return label_id & 0xFF


def _table(predicate: Callable[[Label], bool]) -> NDArray[np.bool_]:
    table = np.zeros(256, dtype=bool)
    for label in LABELS:
        if predicate(label):
            table[_u8(label.id)] = True
    table.flags.writeable = False
    return table


#: The label-id → palette colour table (RGB), 256 × 3; unused ids are black.
PALETTE = np.zeros((256, 3), dtype=np.uint8)
for _label in LABELS:
    PALETTE[_u8(_label.id)] = _label.color
PALETTE.flags.writeable = False

#: Road surface: what the segmentation calls road (S_R).
ROAD_LABELS = _table(lambda lab: lab.name == "road")
#: Flat ground: pixels that show the ground plane itself (category ``flat`` plus terrain and ground).
FLAT_GROUND = _table(lambda lab: lab.category == "flat" or lab.name in ("terrain", "ground"))
#: Pixels that never show ground and so are outside the evaluation.
NEVER_GROUND = _table(
    lambda lab: lab.name in ("unlabeled", "ego vehicle", "rectification border", "out of roi", "license plate")
)
#: The paper's occluders (Sec. II-A): dynamic objects (vehicles, humans) and vegetation.
PAPER_OCCLUDERS = _table(lambda lab: lab.category in ("vehicle", "human") or lab.name == "vegetation")
#: The ground-visibility occluders (default): whatever stands up hides the ground behind it.
GROUND_OCCLUDERS = _table(lambda lab: not FLAT_GROUND[_u8(lab.id)] and not NEVER_GROUND[_u8(lab.id)])

OCCLUDER_SETS: dict[str, np.ndarray] = {"ground": GROUND_OCCLUDERS, "paper": PAPER_OCCLUDERS}


def occluder_table(name: str) -> np.ndarray:
    """The occluder set ``"ground"`` (default: everything that is not flat ground) or ``"paper"``."""
    try:
        return OCCLUDER_SETS[name]
    except KeyError:
        raise ConfigError(f"unknown occluder set {name!r}; choose one of {sorted(OCCLUDER_SETS)}") from None


#: What the decoding tables give a value that is no label of the encoding, counted and then made unlabeled
#: (no labelId is 254: they are 0–33 and the license plate's -1, stored as 255).
_NOT_A_LABEL = 254


def _build_trainid_lut() -> np.ndarray:
    lut = np.full(256, _NOT_A_LABEL, dtype=np.uint8)
    lut[255] = 0  # ignore: a value of the encoding that names no class
    for label in LABELS:
        if 0 <= label.train_id < 255:
            lut[label.train_id] = label.id
    return lut


def _build_labelid_lut() -> np.ndarray:
    lut = np.full(256, _NOT_A_LABEL, dtype=np.uint8)
    for label in LABELS:
        lut[_u8(label.id)] = _u8(label.id)
    return lut


def _colour_owner() -> dict[int, int]:
    """Packed RGB → label id. Shared colours go to the trained class, else the lowest id.

    Black (unlabeled, ego vehicle, border, out of roi, static) → unlabeled;
    (153,153,153) → pole, not polegroup; (0,0,142) → car, not license plate.
    The 19-class trainId palette uses the same colours, so one table decodes both.
    """
    owner: dict[int, int] = {}
    preference = sorted(LABELS, key=lambda lab: (not 0 <= lab.train_id < 255, lab.id < 0, lab.id))
    for label in preference:
        r, g, b = label.color
        owner.setdefault((r << 16) | (g << 8) | b, _u8(label.id))
    owner[0] = UNLABELED
    return owner


_TRAINID_LUT = _build_trainid_lut()
_LABELID_LUT = _build_labelid_lut()
#: The largest labelId but the license plate's (-1, stored as 255).
_MAX_LABEL_ID = max(label.id for label in LABELS)
COLOR_TO_ID: dict[int, int] = _colour_owner()


@functools.cache
def _colour_lut() -> np.ndarray:
    """Packed 0xRRGGBB → label id, all 2**24 colours (16 MiB, built on the first colour decode).

    One gather per pixel decodes a colour mask (timed in docs/benchmarks.md, *Validation*); a
    colour in no palette finds the not-a-label value.
    """
    lut = np.full(1 << 24, _NOT_A_LABEL, dtype=np.uint8)
    keys = np.fromiter(COLOR_TO_ID.keys(), dtype=np.int64)
    lut[keys] = np.fromiter(COLOR_TO_ID.values(), dtype=np.uint8)
    lut.flags.writeable = False
    return lut


def _check_mono(image: np.ndarray, encoding: str) -> None:
    if image.ndim != 2 or image.dtype != np.uint8:
        raise DatasetError(f"{encoding} label image must be H×W uint8, got shape {image.shape} {image.dtype}")


def _decode_colour(image: np.ndarray, bgr: bool) -> np.ndarray:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise DatasetError(f"colour label image must be H×W×3 uint8, got shape {image.shape} {image.dtype}")
    import cv2

    # BGRA viewed as little-endian uint32 is 0xAARRGGBB: mask alpha off, look up the rest.
    bgra = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2BGRA if bgr else cv2.COLOR_RGB2BGRA)
    packed = bgra.view("<u4")[..., 0]
    np.bitwise_and(packed, 0xFFFFFF, out=packed)
    return np.take(_colour_lut(), packed)


def decode_labels(image: np.ndarray, encoding: str) -> np.ndarray:
    """A label image in ``encoding`` to Cityscapes labelIds (uint8, H×W); values that are no label → unlabeled.

    :func:`decode_labels_counted` also says how many pixels that was.
    """
    return decode_labels_counted(image, encoding)[0]


def decode_labels_counted(image: np.ndarray, encoding: str) -> tuple[np.ndarray, int]:
    """(labelIds, pixels whose value was no label of ``encoding``, made unlabeled (0)) of a label image.

    - ``labelIds``: mono8 ids 0–33 (255 = license plate). An image that is already
      clean (contiguous, every id ≤ 33) is returned as it is, not copied: its
      maximum costs much less than the table lookup (docs/benchmarks.md, *Small calls*).
    - ``trainIds``: mono8 trainIds 0–18; 255 (ignore) → unlabeled, and not counted.
    - ``color``: H×W×3 RGB in the 34-class or the 19-class palette; ``color_bgr`` the same in
      OpenCV's channel order.

    A live stream keeps going on such pixels; the count is what lets the node say
    that the mask is of another encoding or was resized with interpolation.
    """
    image = np.asarray(image)
    labels = _decode_marked(image, encoding)
    not_labels = None if labels is image else _not_labels(labels)  # the image itself: its maximum said it is clean
    if not_labels is None:
        return labels, 0
    count = int(np.count_nonzero(not_labels))
    labels[not_labels] = 0
    return labels, count


def invalid_label_pixels(image: np.ndarray, encoding: str) -> tuple[int, int | None]:
    """(pixels whose value is no label of ``encoding``, the first such value) for an undecoded label image.

    :func:`decode_labels` maps such pixels to unlabeled (and counts them), which suits a live stream;
    a label file holding them is corrupt or of another encoding (a lossy JPEG
    saved as PNG, a mask of another label set). For colours the value is 0xRRGGBB.
    """
    image = np.asarray(image)
    marked = _decode_marked(image, encoding)
    not_labels = None if marked is image else _not_labels(marked)
    if not_labels is None:
        return 0, None
    pixel = image[np.unravel_index(int(np.argmax(not_labels)), not_labels.shape)]
    if encoding == "color_bgr":
        pixel = pixel[::-1]
    value = (int(pixel[0]) << 16) | (int(pixel[1]) << 8) | int(pixel[2]) if image.ndim == 3 else int(pixel)
    return int(np.count_nonzero(not_labels)), value


def _decode_marked(image: np.ndarray, encoding: str) -> np.ndarray:
    """labelIds with :data:`_NOT_A_LABEL` where the value is no label (the image itself when it is clean labelIds)."""
    import cv2

    if encoding == "labelIds":
        _check_mono(image, encoding)
        if image.flags.c_contiguous and image.size and int(image.max()) <= _MAX_LABEL_ID:
            return image
        return cv2.LUT(image, _LABELID_LUT)  # a LUT, not fancy indexing: the hot path of every frame
    if encoding == "trainIds":
        _check_mono(image, encoding)
        return cv2.LUT(image, _TRAINID_LUT)
    if encoding in ("color", "color_bgr"):
        return _decode_colour(image, bgr=encoding == "color_bgr")
    raise ConfigError(f"unknown label encoding {encoding!r}; choose one of {', '.join(ENCODINGS)}")


def _not_labels(marked: np.ndarray) -> np.ndarray | None:
    """Where ``marked`` holds :data:`_NOT_A_LABEL`, or None when nowhere (a clean frame allocates no mask)."""
    if marked.size == 0 or int(marked.max()) < _NOT_A_LABEL:
        return None
    not_labels = marked == _NOT_A_LABEL
    return not_labels if not_labels.any() else None


def colorize(label_ids: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """labelIds (H×W uint8) → the Cityscapes palette image (H×W×3 RGB)."""
    rgb: NDArray[np.uint8] = PALETTE[label_ids]
    return rgb
