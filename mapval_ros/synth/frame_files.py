"""The files of one generated frame, in the Cityscapes layout, and its entry in the truth file.

``leftImg8bit``, ``gtFine`` (``labelIds`` and ``color``), ``camera`` and ``vehicle``
JSON under ``<split>/<city>/<name>_*``, the prediction under
``predictions/<city>/``. The vehicle JSON carries the GPS fix and heading *with*
the drawn noise, as a real receiver would; the truth entry has the true pose and
the noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..dataset import VehicleState, write_vehicle
from ..errors import DatasetError
from ..geo import yaw_to_compass
from ..map.tile import MapTile
from .injection import InjectedError
from .options import ErrorSpec
from .raycast import Render, palette_bgr
from .truth import PREDICTIONS_DIR, SynthFrame
from .world import Pose2D


@dataclass(frozen=True)
class GpsNoise:
    """σ of the receiver's error: metres east and north, and degrees of heading (0: none drawn)."""

    position_m: float = 0.0
    heading_deg: float = 0.0

    def draw(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """East, north (m) and heading (deg) error of one fix."""
        east, north = (float(v) for v in rng.normal(0.0, self.position_m, 2)) if self.position_m > 0 else (0.0, 0.0)
        heading = float(rng.normal(0.0, self.heading_deg)) if self.heading_deg > 0 else 0.0
        return east, north, heading


def write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise DatasetError(f"cannot write {path}")


def write_images(
    out: Path, split: str, city: str, name: str, frame: Render, prediction: np.ndarray, camera_json: str
) -> str:
    """The camera image, the ground truth (labelIds and colour), the prediction and the camera JSON; returns the
    prediction's path relative to ``out``."""
    sub = Path(split) / city
    write_png(out / "leftImg8bit" / sub / f"{name}_leftImg8bit.png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    write_png(out / "gtFine" / sub / f"{name}_gtFine_labelIds.png", frame.labels)
    write_png(out / "gtFine" / sub / f"{name}_gtFine_color.png", palette_bgr(frame.labels))
    pred_rel = Path(PREDICTIONS_DIR) / city / f"{name}_pred_labelIds.png"
    write_png(out / pred_rel, prediction)
    camera_path = out / "camera" / sub / f"{name}_camera.json"
    camera_path.parent.mkdir(parents=True, exist_ok=True)
    camera_path.write_text(camera_json)
    return pred_rel.as_posix()


def write_fix(
    out: Path, split: str, city: str, name: str, tile: MapTile, pose: Pose2D, noise: GpsNoise, rng: np.random.Generator
) -> tuple[float, float, float]:
    """The vehicle JSON: the true pose plus a drawn GPS error, and made-up CAN values; returns the error drawn."""
    east, north, dheading = noise.draw(rng)
    gps_lat, gps_lon = (float(v) for v in tile.frame.to_geodetic(pose.x + east, pose.y + north))
    write_vehicle(
        out / "vehicle" / split / city / f"{name}_vehicle.json",
        VehicleState(
            lat=gps_lat,
            lon=gps_lon,
            heading_deg=float(np.mod(float(yaw_to_compass(pose.yaw)) + dheading, 360.0)),
            speed=round(float(rng.uniform(2.0, 14.0)), 4),
            yaw_rate=round(float(rng.normal(0.0, 0.02)), 5),
            outside_temperature=round(float(rng.uniform(5.0, 25.0)), 1),
        ),
    )
    return east, north, dheading


def truth_entry(
    name: str,
    split: str,
    city: str,
    tile: MapTile,
    pose: Pose2D,
    drawn: tuple[float, float, float],
    road_width_m: float,
    parked_cars: int,
    prediction: str,
    spec: ErrorSpec,
    error: InjectedError | None,
) -> SynthFrame:
    """What the truth file says of the frame: the true pose, the GPS error drawn, the injected error."""
    true_lat, true_lon = (float(v) for v in tile.frame.to_geodetic(pose.x, pose.y))
    injected: list[dict[str, object]] = []
    if error is not None:
        injected.append(
            {
                "kind": error.kind,
                "label": error.label,
                "area_m2": error.area_m2,
                "polygon_area_m2": error.polygon_area_m2,
                "polygon_vehicle": [list(p) for p in error.polygon],
            }
        )
    return SynthFrame(
        name=name,
        split=split,
        city=city,
        true_lat=true_lat,
        true_lon=true_lon,
        true_heading_deg=float(yaw_to_compass(pose.yaw)),
        gps_error_east_m=drawn[0],
        gps_error_north_m=drawn[1],
        heading_error_deg=drawn[2],
        road_width_m=road_width_m,
        parked_cars=parked_cars,
        prediction=prediction,
        scheduled_error=str(spec),
        errors=injected,
    )
