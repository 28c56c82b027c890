"""One frame of the study: cleaning, pose, ground truth and prediction at that pose, error cells.

The frame's files go through the dataset reader's checks (:func:`check_frame`),
its pose through the same sources ``mapval validate`` and ``mapval localize``
use (:class:`CorrectedPoses`, :class:`PoseFile`), its labels through the one
:class:`FrameValidator` per calibration and size (:class:`ValidatorCache`). A
frame that cannot be studied (a missing or corrupt file, a position on none of
the maps) gives a record with ``dropped = error`` and the reason, so a resumed
run does not try it again; a bug raises. A studied frame also gives its
:class:`FrameViews`: what the map repair and the second pass over the frames
(on the repaired map) need of its files, so that its label images are read and
decoded once per study.

A :class:`StudyContext` holds the caches and serves one thread: a worker builds
one from the :class:`~.config.StudyConfig` (:func:`context_for`). Its tiles are
cut on a fixed grid (:mod:`.tiles`), so a frame's record is the same whichever
worker computes it after whichever frames.
"""

from __future__ import annotations

import math
import threading
import zlib
from dataclasses import asdict, dataclass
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
from ..map.coverage import no_road_near
from ..map.tile_cache import REACH_MARGIN_M
from ..validation.camera import CameraModel
from ..validation.metrics import BevFrame
from ..validation.roi import Roi
from ..validation.validator import FrameValidator
from .cleaning import DROPPED_GROUND, ground_pixels
from .config import StudyConfig
from .pixels import pixel_counts
from .record import STUDIED, UNUSABLE, FrameRecord
from .roads import frame_roads
from .tiles import snapped_tiles


class _MapSlot:
    """One map of the study: its tiles for validation, its extent, and its correction."""

    def __init__(self, config: StudyConfig, index: int, validators: ValidatorCache) -> None:
        self.index = index
        self.source = open_map(config.maps[index], map_format=config.map_format)
        reach = config.grid.reach_m + REACH_MARGIN_M
        self.extent = MapExtent(self.source.bbox, reach)
        # Every tile also holds the roads within the coverage radius of its poses (:func:`no_road_near` needs them).
        coverage = config.coverage_radius + REACH_MARGIN_M
        self.corrector: CorrectedPoses | None = None
        if config.poses is None:
            # The correction's tiles too depend on the pose alone (:mod:`.tiles`); they reach further than the
            # view, so they serve the validation as well (cut once a grid cell, not twice).
            search = CorrectedPoses.reach_m(config.grid, config.search_radius)
            tiles = snapped_tiles(self.source, max(search, coverage))
            self.corrector = CorrectedPoses(
                self.source, validators, config.grid, config.method, config.search_radius, tiles
            )
        if self.corrector is not None:
            self.tiles = self.corrector.tiles
        else:
            self.tiles = snapped_tiles(self.source, max(reach, coverage))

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


_Warped = tuple[FrameValidator, BevFrame]


@dataclass(frozen=True)
class _Read:
    """What the study takes of a frame's files: its calibration, GPS pose (when correcting), and ground truth and
    prediction warped into the BEV, each with the validator of its image size."""

    camera: CameraModel
    gps: GeoPose | None
    truth: _Warped
    prediction: _Warped

    def packed(self) -> FrameViews:
        return FrameViews(
            self.camera,
            self.gps,
            *((v.image_size, zlib.compress(f.labels.tobytes(), 1)) for v, f in (self.truth, self.prediction)),
        )


@dataclass(frozen=True)
class FrameViews:
    """A studied frame's :class:`_Read`, small and picklable: the second pass (on the repaired map) is handed it
    and decodes no PNG (the BEV labels of a 2048×1024 frame are a few kB compressed, its PNGs
    two decodes of ~12 ms each)."""

    camera: CameraModel
    gps: GeoPose | None
    truth: tuple[tuple[int, int], bytes]
    prediction: tuple[tuple[int, int], bytes]

    def unpacked(self, validators: ValidatorCache) -> _Read:
        return _Read(
            self.camera, self.gps, self._warped(validators, self.truth), self._warped(validators, self.prediction)
        )

    def truth_bev(self, validators: ValidatorCache) -> BevFrame:
        """The ground truth in the BEV alone: what the map repair learns from (it needs no prediction)."""
        return self._warped(validators, self.truth)[1]

    def _warped(self, validators: ValidatorCache, view: tuple[tuple[int, int], bytes]) -> _Warped:
        size, packed = view
        v = validators.get(self.camera, size)
        labels = np.frombuffer(zlib.decompress(packed), dtype=np.uint8).reshape(v.grid.shape)
        return v, BevFrame(labels, v.cell_class, v.grid.cell_area)


#: A frame's record and, when it was studied, its views.
Measured = tuple[FrameRecord, FrameViews | None]


class StudyContext:
    """The maps, caches and pose source of a study, for one thread at a time (the validators keep scratch buffers)."""

    def __init__(self, config: StudyConfig) -> None:
        self.config = config
        roi = Roi.from_mask(config.roi) if config.roi is not None else None
        self.validators = ValidatorCache(config.grid, roi, config.occluders, config.edge_tolerance)
        self.maps = [_MapSlot(config, i, self.validators) for i in range(len(config.maps))]
        self.pose_file = PoseFile(config.poses) if config.poses is not None else None
        self.vehicle = VehiclePoses()

    def _locate(self, frame: FrameRef, gps: GeoPose | None, truth: _Warped) -> tuple[_MapSlot, GeoPose, dict[str, Any]]:
        """The map, the pose to validate at, and the correction's fields (dice before it among them)."""
        if self.pose_file is None:
            assert gps is not None  # correcting: the vehicle JSON was read
            slot = self._slot(frame, gps, correcting=True)
            assert slot.corrector is not None
            result = slot.corrector.correct(frame.name, gps, *truth)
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

    def measure(self, frame: FrameRef, prediction: str | None, views: FrameViews | None = None) -> Measured:
        """The frame's record and, when it was studied, its views for a second pass; a frame that cannot be
        studied gives ``dropped = error``. With ``views`` (of a first pass) its label images are not read again."""
        try:
            if views is None:
                read = self._read(frame, prediction)
                if isinstance(read, dict):
                    return FrameRecord(frame.name, frame.split, frame.city, **read), None
                views = read.packed()
            else:
                read = views.unpacked(self.validators)
            return FrameRecord(frame.name, frame.split, frame.city, **self._measure(frame, read)), views
        except MapvalError as exc:
            note = f"{type(exc).__name__}: {exc}"
            return FrameRecord(frame.name, frame.split, frame.city, UNUSABLE, note=note), None

    def _read(self, frame: FrameRef, prediction: str | None) -> _Read | dict[str, Any]:
        """The frame's files checked, decoded and warped, or the fields of a frame dropped for its ground truth;
        the ground truth is decoded once, for every use."""
        if prediction is None:
            raise DatasetError(f"no prediction for {frame.name} in {self.config.predictions}")
        check = check_frame(frame, Path(prediction), vehicle=self.pose_file is None)
        assert frame.label_ids is not None  # check_frame raised otherwise
        gt = read_label_png(frame.label_ids, "labelIds")
        ground = ground_pixels(gt)
        if ground:
            return {"dropped": DROPPED_GROUND, "note": f"{ground} ground-truth pixels labelled ground"}
        pred = read_label_png(prediction, self.config.label_encoding)
        gt_validator = self.validators.get(check.camera, (gt.shape[1], gt.shape[0]))
        validator = self.validators.get(check.camera, (pred.shape[1], pred.shape[0]))
        return _Read(
            check.camera,
            check.vehicle.pose if check.vehicle is not None else None,  # read when correcting
            (gt_validator, gt_validator.bev_frame(gt)),
            (validator, validator.bev_frame(pred)),
        )

    def _measure(self, frame: FrameRef, read: _Read) -> dict[str, Any]:
        """The record's fields but the frame's name."""
        slot, pose, correction = self._locate(frame, read.gps, read.truth)
        before = read.gps if read.gps is not None else pose  # the GPS fix, or with --poses the pose given
        not_judged = no_road_near(slot.tiles.around(before), before.lat, before.lon, self.config.coverage_radius)
        gt_validator, gt = read.truth
        if self.pose_file is not None and frame.vehicle is not None:
            correction["dice_before"] = self._dice_at_vehicle_pose(frame, slot, gt_validator, gt)
        tile = slot.tiles.around(pose)
        at = gt_validator.map_view(tile, pose)  # one map raster for both: the same grid and pose
        truth = gt_validator.validate(gt, tile, pose, map_view=at)
        validator, pred = read.prediction
        result = validator.validate(pred, tile, pose, attribution=True, map_view=at)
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
            "not_judged": not_judged,
            "note": "; ".join(n for n in (correction["note"], p.note) if n),
            "roads": frame_roads(result.attribution) if result.attribution is not None else [],
        }

    def _dice_at_vehicle_pose(self, frame: FrameRef, slot: _MapSlot, validator: FrameValidator, gt: BevFrame) -> float:
        """With ``--poses``: the ground truth's dice at the vehicle JSON's pose, the 'before' of the correction."""
        try:
            gps = self.vehicle.pose(frame)
        except DatasetError:
            return math.nan
        if not slot.reaches(frame.name, gps, correcting=False):
            return math.nan
        return gt.dice(validator.map_road(slot.tiles.around(gps), gps))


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


def measure_frame(
    config: StudyConfig, frame: FrameRef, prediction: str | None, views: FrameViews | None = None
) -> Measured:
    """The task every executor runs: one frame's record (and views), in the calling thread's context."""
    return context_for(config).measure(frame, prediction, views)
