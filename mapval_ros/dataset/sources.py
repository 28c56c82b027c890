"""Where a frame's pose comes from: the one question ``validate`` asks per frame, whatever answers it.

The vehicle JSON (:class:`VehiclePoses`), a ``poses.csv``
(:class:`~mapval_ros.localize.poses.PoseFile`) and the localization correction
(:class:`~mapval_ros.localize.corrected.CorrectedPoses`) all answer it the same way.
"""

from __future__ import annotations

from typing import Protocol

from ..errors import DatasetError
from ..geo import GeoPose
from .cityscapes import FrameRef
from .vehicle import read_vehicle


class PoseSource(Protocol):
    """Gives the map pose of a frame; raises a :class:`~mapval_ros.errors.MapvalError` when it has none."""

    def pose(self, frame: FrameRef) -> GeoPose: ...


class VehiclePoses:
    """Frame poses from the Cityscapes vehicle JSON (GNSS fix and compass heading)."""

    def pose(self, frame: FrameRef) -> GeoPose:
        if frame.vehicle is None:
            raise DatasetError(f"no vehicle JSON for {frame.name}")
        return read_vehicle(frame.vehicle).pose
