"""Cityscapes-layout datasets: the frames of a split, their files read and checked, and where their poses come from.

:class:`CityscapesDataset` lists frames (:mod:`.cityscapes`); :mod:`.vehicle` and
:mod:`.images` read their files, :func:`check_frame` checks them against each
other (:mod:`.checks`). A run over many frames asks a :class:`PoseSource` for each
frame's pose (:mod:`.sources`) and keeps its map tile and validators between
frames (:mod:`.caches`); :mod:`.frame_loop` is the loop itself (skips, stops on a
signal) and :mod:`.atomic_output` writes its output whole or not at all.
"""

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
