"""Cityscapes-layout datasets: the frames of a split, their files read and checked, and where their poses come from.

:class:`CityscapesDataset` lists frames (:mod:`.cityscapes`); :mod:`.vehicle` and
:mod:`.images` read their files, :func:`check_frame` checks them against each
other (:mod:`.checks`). A run over many frames asks a :class:`PoseSource` for each
frame's pose (:mod:`.sources`) and keeps its map tile and validators between
frames (:mod:`.caches`); :mod:`.atomic_output` writes its output whole or not at all.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .. import lazy

if TYPE_CHECKING:
    from .checks import MAX_LABEL_DOWNSCALE, FrameCheck, check_frame
    from .cityscapes import ALL, FINE_SPLITS, CityscapesDataset, FrameRef, find_predictions, parse_name
    from .images import png_size, read_image, read_label_png
    from .sources import PoseSource, VehiclePoses
    from .vehicle import VehicleState, read_vehicle, write_vehicle

__all__ = [
    "ALL",
    "FINE_SPLITS",
    "MAX_LABEL_DOWNSCALE",
    "CityscapesDataset",
    "FrameCheck",
    "FrameRef",
    "PoseSource",
    "VehiclePoses",
    "VehicleState",
    "check_frame",
    "find_predictions",
    "parse_name",
    "png_size",
    "read_image",
    "read_label_png",
    "read_vehicle",
    "write_vehicle",
]

__getattr__ = lazy.exports(
    __name__,
    {
        "MAX_LABEL_DOWNSCALE": ".checks",
        "FrameCheck": ".checks",
        "check_frame": ".checks",
        "ALL": ".cityscapes",
        "FINE_SPLITS": ".cityscapes",
        "CityscapesDataset": ".cityscapes",
        "FrameRef": ".cityscapes",
        "find_predictions": ".cityscapes",
        "parse_name": ".cityscapes",
        "png_size": ".images",
        "read_image": ".images",
        "read_label_png": ".images",
        "PoseSource": ".sources",
        "VehiclePoses": ".sources",
        "VehicleState": ".vehicle",
        "read_vehicle": ".vehicle",
        "write_vehicle": ".vehicle",
    },
)
