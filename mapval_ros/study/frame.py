"""One frame of the study: cleaning, pose, ground truth and prediction at that pose, error cells.

The frame's files go through the dataset reader's checks (:func:`check_frame`),
its pose through the same sources ``mapval validate`` and ``mapval localize``
use (:class:`CorrectedPoses`, :class:`PoseFile`), its labels through the one
:class:`FrameValidator` per calibration and size (:class:`ValidatorCache`). A
frame that cannot be studied (a missing or corrupt file, a position on none of
the maps) gives a record with ``dropped = error`` and the reason, so a resumed
run does not try it again; a bug raises.

A :class:`StudyContext` holds the caches and serves one thread: a worker builds
one from the :class:`~.config.StudyConfig` (:func:`context_for`). Its tiles are
cut on a fixed grid (:mod:`.tiles`), so a frame's record is the same whichever
worker computes it after whichever frames.
"""

from __future__ import annotations

import math
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..dataset import FrameRef, VehiclePoses, check_frame, read_label_png
from ..dataset.caches import MapExtent, ValidatorCache
from ..errors import DatasetError, MapvalError
from ..geo import GeoPose
from ..localize.corrected import CorrectedPoses
from ..localize.poses import PoseFile
from ..map import open_map
from ..validation.roi import Roi
from ..validation.validator import FrameValidator
from .cleaning import DROPPED_GROUND, ground_pixels
from .config import StudyConfig
from .pixels import pixel_counts
from .record import STUDIED, UNUSABLE, FrameRecord
from .roads import frame_roads
from .tiles import SnappedTiles


class _MapSlot:
    """One map of the study: its tiles for validation, its extent, and its correction."""

    def __init__(self, config: StudyConfig, index: int, validators: ValidatorCache) -> None:
        self.index = index
        self.source = open_map(config.maps[index], map_format=config.map_format)
        self.tiles = SnappedTiles(self.source, reach_m=config.grid.reach_m + 5.0)
        self.extent = MapExtent(self.source.bbox, self.tiles.reach_m)
        self.corrector: CorrectedPoses | None = None
        if config.poses is None:
            # The correction's tiles too depend on the pose alone (:mod:`.tiles`).
            tiles = SnappedTiles(self.source, CorrectedPoses.reach_m(config.grid, config.search_radius))
            self.corrector = CorrectedPoses(
                self.source, validators, config.grid, config.method, config.search_radius, tiles
            )

    def reaches(self, name: str, pose: GeoPose, correcting: bool) -> bool:
        extent = self.extent
        if correcting:
            assert self.corrector is not None  # a study without --poses corrects on every map
            extent = self.corrector.extent
        try:
            extent.check(name, pose)
        except DatasetError:
            return False
        return True


class StudyContext:
    """The maps, caches and pose source of a study, for one thread at a time (the validators keep scratch buffers)."""

    def __init__(self, config: StudyConfig) -> None:
        self.config = config
        roi = Roi.from_mask(config.roi) if config.roi is not None else None
        self.validators = ValidatorCache(config.grid, roi, config.occluders)
        self.maps = [_MapSlot(config, i, self.validators) for i in range(len(config.maps))]
        self.pose_file = PoseFile(config.poses) if config.poses is not None else None
        self.vehicle = VehiclePoses()

    def _locate(self, frame: FrameRef, gps: GeoPose | None, gt: np.ndarray) -> tuple[_MapSlot, GeoPose, dict[str, Any]]:
        """The map, the pose to validate at, and the correction's fields (dice before it among them)."""
        if self.pose_file is None:
            assert gps is not None  # correcting: the vehicle JSON was read
            slot = self._slot(frame, gps, correcting=True)
            assert slot.corrector is not None
            result = slot.corrector.result(frame, gt)
            return (
                slot,
                result.pose,
                {
                    "corrected": int(result.corrected),
                    "shift_m": result.shift_m,
                    "confidence": result.confidence,
                    "dice_before": result.dice_before,
                    "note": "" if result.corrected else result.reason,
                },
            )
        pose = self.pose_file.pose(frame)
        slot = self._slot(frame, pose, correcting=False)
        record = self.pose_file.records[frame.name]
        return (
            slot,
            pose,
            {
                "corrected": int(record.corrected),
                "shift_m": _number(record.fields.get("shift_m")),
                "confidence": _number(record.fields.get("confidence")),
                "dice_before": math.nan,
                "note": "",
            },
        )

    def _slot(self, frame: FrameRef, pose: GeoPose, correcting: bool) -> _MapSlot:
        for slot in self.maps:
            if slot.reaches(frame.name, pose, correcting):
                return slot
        raise DatasetError(f"{frame.name}: position {pose.lat:.6f}, {pose.lon:.6f} is on none of the maps")

    def measure(self, frame: FrameRef, prediction: str | None) -> FrameRecord:
        """The frame's record; a frame that cannot be studied gives ``dropped = error``."""
        try:
            return FrameRecord(frame.name, frame.split, frame.city, **self._measure(frame, prediction))
        except MapvalError as exc:
            return FrameRecord(frame.name, frame.split, frame.city, UNUSABLE, note=f"{type(exc).__name__}: {exc}")

    def _measure(self, frame: FrameRef, prediction: str | None) -> dict[str, Any]:
        """The record's fields but the frame's name; the ground truth is decoded once, for every use."""
        if prediction is None:
            raise DatasetError(f"no prediction for {frame.name} in {self.config.predictions}")
        correcting = self.pose_file is None
        check = check_frame(frame, Path(prediction), vehicle=correcting)
        assert frame.label_ids is not None  # check_frame raised otherwise
        gt = read_label_png(frame.label_ids, "labelIds")
        ground = ground_pixels(gt)
        if ground:
            return {"dropped": DROPPED_GROUND, "note": f"{ground} ground-truth pixels labelled ground"}
        pred = read_label_png(prediction, self.config.label_encoding)
        gps = check.vehicle.pose if check.vehicle is not None else None  # read when correcting
        slot, pose, correction = self._locate(frame, gps, gt)
        gt_validator = self.validators.get(check.camera, (gt.shape[1], gt.shape[0]))
        if not correcting and frame.vehicle is not None:
            correction["dice_before"] = self._dice_at_vehicle_pose(frame, slot, gt_validator, gt)
        tile = slot.tiles.around(pose)
        truth = gt_validator.validate(gt, tile, pose)
        validator = self.validators.get(check.camera, (pred.shape[1], pred.shape[0]))
        result = validator.validate(pred, tile, pose, attribution=True)
        counts = pixel_counts(truth.frame, result.frame, result.errors)
        t, p = truth.metrics, result.metrics
        return {
            "dropped": STUDIED,
            "map": slot.index,
            "lat": pose.lat,
            "lon": pose.lon,
            "heading_deg": pose.heading_deg,
            **correction,
            "dice_gt": t.dice,
            "ios_gt": t.ios,
            "iom_gt": t.iom,
            "dice_pred": p.dice,
            "ios_pred": p.ios,
            "iom_pred": p.iom,
            "fp_area_m2": p.fp_area_m2,
            "fn_area_m2": p.fn_area_m2,
            **{f"{k}_cells": v for k, v in asdict(counts).items()},
            "cell_area_m2": p.cell_area,
            "note": "; ".join(n for n in (correction["note"], p.note) if n),
            "roads": frame_roads(result.attribution) if result.attribution is not None else [],
        }

    def _dice_at_vehicle_pose(
        self, frame: FrameRef, slot: _MapSlot, validator: FrameValidator, gt: np.ndarray
    ) -> float:
        """With ``--poses``: the ground truth's dice at the vehicle JSON's pose, the 'before' of the correction."""
        try:
            gps = self.vehicle.pose(frame)
        except DatasetError:
            return math.nan
        if not slot.reaches(frame.name, gps, correcting=False):
            return math.nan
        return validator.bev_frame(gt).dice(validator.map_road(slot.tiles.around(gps), gps))


def _number(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


_local = threading.local()


def context_for(config: StudyConfig) -> StudyContext:
    """This thread's context for ``config``, built on first use (a worker process or Dask thread keeps it)."""
    held = getattr(_local, "context", None)
    if held is None or held.config != config:
        held = _local.context = StudyContext(config)
    return held


def measure_frame(config: StudyConfig, frame: FrameRef, prediction: str | None) -> FrameRecord:
    """The task every executor runs: one frame's record, in the calling thread's context."""
    return context_for(config).measure(frame, prediction)
