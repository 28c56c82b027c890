"""Planning a city's bag in the parent: which frames, with which calibration, at which bag times.

Each frame's files are checked here (``dataset.check_frame``: present, a
calibration that projects, a plausible vehicle state, label images of the
calibrated size or an integer downscale of it), before any worker starts,
so a frame skipped for what its files say takes no time slot. Cities were
recorded with different calibrations, and a bag carries one ``/tf_static``
and one parameters file: the most common calibration of the city goes there,
and a warning names the frames that differ (their CameraInfo keeps their own).

Time: gtFine frames are single frames of separate snippets, so they get
synthetic times: sorted by frame name, frame k at ``START_NS + k / rate``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..dataset import CityscapesDataset, check_frame
from ..errors import CalibrationError, DatasetError, Worded
from ..geo import GeoPose
from ..validation.camera import CameraModel
from .frames import PARAMS_FILE, FrameJob
from .options import ConvertOptions

#: Bag time of the first frame: 2015-01-01T00:00:00Z (fixed, so a conversion is reproducible byte for byte).
START_NS = 1_420_070_400 * 1_000_000_000


@dataclass
class CityPlan:
    """The frames of one city to decode, in bag order, and the calibration of its ``/tf_static``."""

    jobs: list[FrameJob] = field(default_factory=list)
    reference: CameraModel | None = None
    warnings: list[str] = field(default_factory=list)


def plan_city(
    dataset: CityscapesDataset,
    city: str,
    options: ConvertOptions,
    predictions: dict[str, Path] | None,
    poses: dict[str, GeoPose] | None,
    skip: Callable[[str, str], None],
) -> CityPlan:
    """The city's frames that can be converted; ``skip(frame name, reason)`` is told of each that cannot."""
    planned = _checked_jobs(dataset, city, options, predictions, skip)
    plan = CityPlan()
    if not planned:
        return plan
    plan.reference, odd = _reference_calibration(planned)
    if odd:
        shown = ", ".join(odd[:8]) + (f" and {len(odd) - 8} more" if len(odd) > 8 else "")
        plan.warnings.append(
            f"{city}: {len(odd)} of {len(planned)} frames have a calibration that differs from the "
            f"one in /tf_static and {PARAMS_FILE}: {shown} (their CameraInfo keeps their own "
            "intrinsics)"
        )
    period_ns = 1e9 / options.rate
    for k, job in enumerate(planned):
        corrected = poses.get(job.ref.name) if poses is not None else None
        plan.jobs.append(replace(job, stamp_ns=START_NS + round(k * period_ns), corrected=corrected))
    if poses is not None:
        unposed = sum(1 for job in plan.jobs if job.corrected is None)
        if unposed:
            plan.warnings.append(
                f"{city}: {unposed} of {len(plan.jobs)} frames have no corrected pose in {options.poses}"
            )
    return plan


def _checked_jobs(
    dataset: CityscapesDataset,
    city: str,
    options: ConvertOptions,
    predictions: dict[str, Path] | None,
    skip: Callable[[str, str], None],
) -> list[FrameJob]:
    """The city's frames whose files are there and pass the frame checks, in bag order, not yet stamped."""
    planned: list[FrameJob] = []
    for ref in dataset.frames(options.split, [city]):
        prediction = predictions.get(ref.name) if predictions is not None else None
        try:
            if ref.label_ids is None:
                raise DatasetError("missing gtFine labelIds")
            if options.images != "none" and ref.image is None:
                raise DatasetError("missing leftImg8bit image")
            if predictions is not None and prediction is None:
                raise DatasetError("missing prediction")
            checked = check_frame(ref, prediction)
        except (DatasetError, CalibrationError) as exc:
            skip(ref.name, Worded.of(exc))
            continue
        state = checked.vehicle
        planned.append(
            FrameJob(
                ref,
                ref.label_ids,
                ref.image if options.images != "none" else None,
                0,
                checked.camera,
                (state.lat, state.lon, state.pose.yaw, state.speed, state.yaw_rate),
                prediction,
                options.prediction_encoding,
                None,
                options.images,
            )
        )
    return planned


def _reference_calibration(planned: list[FrameJob]) -> tuple[CameraModel, list[str]]:
    """The calibration most frames share (the bag's ``/tf_static``), and the frames whose calibration differs."""
    counts = Counter(_calibration_key(job.camera) for job in planned)
    reference_key = counts.most_common(1)[0][0]
    reference = next(job.camera for job in planned if _calibration_key(job.camera) == reference_key)
    return reference, [job.ref.name for job in planned if _calibration_key(job.camera) != reference_key]


def _calibration_key(camera: CameraModel) -> tuple[float, ...]:
    return tuple(getattr(camera, n) for n in ("fx", "fy", "u0", "v0", "x", "y", "z", "roll", "pitch", "yaw"))
