"""The truth file of a generated dataset (``synth_truth.json``): what was drawn for each frame.

The true pose, the GPS and heading noise added, and the injected prediction
errors, which the tests and the study compare the validator's findings with.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DatasetError

if TYPE_CHECKING:  # osmium and shapely: not for mapval synth --help, which reads this module's file names
    from .map_error import MapDistortion

TRUTH_FILE = "synth_truth.json"
#: Beside it in ROOT, with service roads left unmapped (``MapDistortion.unmapped_service``): the map to validate with.
ERROR_MAP_FILE = "map.osm.pbf"
#: The folder of the predictions, beside it in ROOT.
PREDICTIONS_DIR = "predictions"


@dataclass(frozen=True)
class SynthFrame:
    """What was written for one frame, and the truths a test compares the validator with."""

    name: str
    split: str
    city: str
    true_lat: float
    true_lon: float
    true_heading_deg: float
    gps_error_east_m: float
    gps_error_north_m: float
    heading_error_deg: float
    road_width_m: float
    parked_cars: int
    prediction: str
    scheduled_error: str
    errors: list[dict]


@dataclass(frozen=True)
class TruthRun:
    """What one ``synthesize`` run drew its frames with: the map, the seeds, the image size, the noise, the world."""

    map_path: Path
    seed: int
    world_seed: int
    size: tuple[int, int]
    gps_noise_m: float
    heading_noise_deg: float
    map_error: MapDistortion
    unmapped: np.ndarray

    def to_dict(self) -> dict[str, object]:
        return {
            "map": str(self.map_path),
            "seed": self.seed,
            "world_seed": self.world_seed,
            "image_size": list(self.size),
            "gps_noise_m": self.gps_noise_m,
            "heading_noise_deg": self.heading_noise_deg,
            "map_error": {**asdict(self.map_error), "unmapped_way_ids": [int(w) for w in self.unmapped]},
        }


def merge_truth(path: Path, frames: list[SynthFrame], run: TruthRun) -> None:
    """Add this run's frames to the truth file (same-named frames are replaced)."""
    existing: dict[str, dict] = {}
    if path.is_file():
        try:
            existing = {f["name"]: f for f in json.loads(path.read_text())["frames"]}
        except (ValueError, KeyError, TypeError) as exc:
            raise DatasetError(f"{path}: not a synth truth file ({exc}); remove it or write elsewhere") from None
    for frame in frames:
        existing[frame.name] = {**asdict(frame), **run.to_dict()}
    doc = {
        "generator": "mapval synth",
        "conventions": (
            "true_* is the vehicle origin (ground below the rear axle) and compass heading; the vehicle "
            "JSON holds true + gps_error (east/north m) and + heading_error; polygon_vehicle is in the "
            "vehicle frame (x forward, y left, m); area_m2 is the visible ground of the wrong kind "
            "inside it (fp: map non-road painted road; fn: map road painted non-road)"
        ),
        "frames": [existing[k] for k in sorted(existing)],
    }
    path.write_text(json.dumps(doc, indent=1) + "\n")


def read_truth(root: str | Path) -> dict[str, dict]:
    """The truth file of a generated dataset: frame name → its record.

    The library writes the file (:func:`merge_truth`) and reads it here, so its format is known in one place;
    what reads it is a user's check of the validator against what was drawn (docs/datasets.md), the benches
    and the tests, none of them in the library."""
    path = Path(root) / TRUTH_FILE
    try:
        return {f["name"]: f for f in json.loads(path.read_text())["frames"]}
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"{path}: not a synth truth file ({exc})") from None
