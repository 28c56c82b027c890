"""Write a generated Cityscapes-layout dataset: poses along a map's roads, ray-cast frames, predictions, truths.

The output is read by the same :class:`~mapval_ros.dataset.CityscapesDataset`
that reads real Cityscapes, so every file follows Cityscapes' names and formats
(:mod:`.frame_files`), all under ``<split>/<city>/<city>_<seq>_000019_*``; the
true pose, the noise drawn and the injected prediction errors go to
``ROOT/synth_truth.json`` (merged by frame name when the file exists).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..errors import ConfigError, DatasetError, ParameterError
from ..geo import LocalFrame, box_circle, grow_box
from ..map import OsmRoadSource, RoadSource, open_map
from ..map.roads import build_tile
from ..map.tile import MapTile
from ..validation.camera import EXAMPLE_CALIBRATION, CameraModel
from .frame_files import GpsNoise, truth_entry, write_fix, write_images
from .injection import inject_error
from .map_error import MapDistortion, write_map_without
from .options import CITY_NAME, DEFAULT_ERRORS, ErrorSpec, default_city, parse_errors
from .raycast import render
from .town import write_town
from .truth import ERROR_MAP_FILE, TRUTH_FILE, SynthFrame, TruthRun, merge_truth
from .world import GroundRaster, Pose2D, place_parked_cars

#: Cityscapes annotates the 20th frame of each 30-frame snippet: every name ends in _000019.
FRAME_NUMBER = "000019"
_MIN_SEGMENT_M = 8.0
#: A pose is kept when at least this share of the 6–30 m × ±2 m corridor ahead is road: the camera looks down a street.
_MIN_ROAD_AHEAD = 0.6
_POSE_TRIES = 500
#: Poses are drawn within this radius of the map's centre (a city-sized extract needs no city-sized tile).
SAMPLE_RADIUS_M = 3000.0
#: Poses keep this far inside the tile: the world raster around a vehicle reaches 90 m (+ the march to its corner).
_VIEW_MARGIN_M = 150.0


def sample_poses(tile: MapTile, count: int, rng: np.random.Generator) -> list[tuple[Pose2D, float]]:
    """``count`` poses on the right lane of the tile's roads, heading along the road: (pose, road width).

    Segments are drawn by length; the direction of travel is either way along the
    road (OSM one-way flags are not part of a tile); the vehicle keeps right of
    the centre line by a quarter of the width. A pose is kept when the street ahead
    is road for most of the view, so the camera does not face a wall at a dead end.
    Only segments at least the view margin inside the tile are used, so every road
    the camera can see is in the tile.
    """
    seg = tile.segments
    middle = 0.5 * (seg.start + seg.end)
    inside = (
        np.hypot(middle[:, 0] - tile.center_xy[0], middle[:, 1] - tile.center_xy[1]) <= tile.radius_m - _VIEW_MARGIN_M
    )
    usable = np.flatnonzero((seg.length >= _MIN_SEGMENT_M) & inside)
    if len(usable) == 0:
        raise DatasetError(
            f"the map has no road segment of at least {_MIN_SEGMENT_M:.0f} m, {_VIEW_MARGIN_M:.0f} m "
            "inside the tile, to place a vehicle on"
        )
    weights = seg.length[usable] / seg.length[usable].sum()
    corridor = shapely.box(6.0, -2.0, 30.0, 2.0)
    corner = np.asarray(corridor.exterior.coords)
    poses: list[tuple[Pose2D, float]] = []
    for _ in range(_POSE_TRIES * count):
        i = int(rng.choice(usable, p=weights))
        direction = seg.direction[i] * (1.0 if rng.random() < 0.5 else -1.0)
        t = float(rng.uniform(0.1, 0.9)) * seg.length[i]
        width = float(seg.width[i])
        right = np.array([direction[1], -direction[0]])
        xy = seg.start[i] + seg.direction[i] * t + right * width / 4.0
        pose = Pose2D(float(xy[0]), float(xy[1]), math.atan2(direction[1], direction[0]))
        ahead = shapely.Polygon(np.column_stack(pose.to_world(corner[:, 0], corner[:, 1])))
        if tile.road_area(ahead).area >= _MIN_ROAD_AHEAD * ahead.area:
            poses.append((pose, width))
            if len(poses) == count:
                return poses
    raise DatasetError(f"found only {len(poses)} of {count} poses with a street ahead on this map")


def _whole_map_circle(source: RoadSource) -> tuple[float, float, float]:
    """Centre (lat, lon) and radius (m) of the circle over the whole map (its half diagonal, with room for the view
    beyond the last pose), at most :data:`SAMPLE_RADIUS_M`: where poses are drawn."""
    lat0, lon0, half_diag = box_circle(source.bbox)
    return lat0, lon0, min(half_diag + 150.0, SAMPLE_RADIUS_M)


def world_tile(source: RoadSource, error: MapDistortion, rng: np.random.Generator) -> tuple[MapTile, np.ndarray]:
    """The tile of the world the frames are drawn from: the whole map with ``error`` applied (no error: the map's
    own tile), and the ids of the ways the map lacks."""
    lat0, lon0, radius = _whole_map_circle(source)
    if not error.any:
        return source.tile(lat0, lon0, radius), np.zeros(0, dtype=np.int64)
    roads = source.candidates(grow_box((lon0, lat0, lon0, lat0), radius + 0.5 * source.max_width))
    world, unmapped = error.perturb(roads, LocalFrame(lat0, lon0), rng)
    return build_tile(world, lat0, lon0, radius), unmapped


def synthesize(
    out: str | Path,
    map_path: str | Path | None = None,
    city: str | None = None,
    split: str = "val",
    frames: int = 6,
    seed: int = 0,
    gps_noise_m: float = 0.0,
    heading_noise_deg: float = 0.0,
    size: tuple[int, int] = (2048, 1024),
    calibration: dict | None = None,
    errors: str | list[ErrorSpec] = DEFAULT_ERRORS,
    progress: Callable[[], None] | None = None,
    map_format: str = "auto",
    map_error: MapDistortion = MapDistortion(),  # noqa: B008 - frozen, so a shared default is safe
    world_seed: int | None = None,
) -> list[SynthFrame]:
    """Generate ``frames`` frames into the Cityscapes tree ``out``; returns what was written.

    Frame ``i`` gets entry ``i mod len(errors)`` of the error schedule (:func:`parse_errors`).
    Without ``map_path`` the town (:mod:`mapval_ros.synth.town`) is written to
    ``out/town.osm`` first and used; ``map_format`` is :func:`~mapval_ros.map.open_map`'s.
    ``progress`` is called once per frame written. With ``map_error`` the frames are drawn from a world that
    differs from the map (:mod:`.map_error`); when it leaves service roads unmapped, the map to validate against
    is written to ``out/map.osm.pbf`` (an OSM input only) and the truth file names it.

    ``world_seed`` (default ``seed``) draws the world: the town and the map error. ``seed`` draws the drive:
    poses, parked cars, prediction errors, GPS noise. Two runs with one world seed and two seeds are two
    drives over the same erroneous world, as a fleet meets one real city twice.
    """
    out = Path(out)
    schedule = _check_options(frames, gps_noise_m, heading_noise_deg, split, errors)
    world_seed = seed if world_seed is None else world_seed
    if map_path is None:
        map_path = write_town(out / "town.osm", seed=world_seed)
        city = city or default_city(None)
    map_path = Path(map_path)
    city = city or default_city(map_path)
    if not CITY_NAME.match(city):
        raise ConfigError(
            f"city must be lower-case letters, digits and '-' (no '_': it separates the name parts), not {city!r}"
        )
    camera, camera_json = _camera(calibration, size)
    tile, unmapped, map_path = _world(out, map_path, map_format, map_error, world_seed)
    drive = _Drive(out, split, city, camera, camera_json, tile, GpsNoise(gps_noise_m, heading_noise_deg), seed)
    written: list[SynthFrame] = []
    for index, (pose, width) in enumerate(sample_poses(tile, frames, np.random.default_rng(seed))):
        written.append(drive.write_frame(index, pose, width, schedule[index % len(schedule)]))
        if progress is not None:
            progress()
    run = TruthRun(map_path, seed, world_seed, size, gps_noise_m, heading_noise_deg, map_error, unmapped)
    merge_truth(out / TRUTH_FILE, written, run)
    return written


def _camera(calibration: dict | None, size: tuple[int, int]) -> tuple[CameraModel, str]:
    """The camera the frames are drawn with (the calibration scaled to ``size``), and the calibration's JSON
    written beside every frame: at its native size, as Cityscapes ships it, so a reader scales it to the images
    as it does for real Cityscapes."""
    native = CameraModel.from_json(calibration or EXAMPLE_CALIBRATION)
    camera = native if size == native.image_size else native.scaled(*size)
    return camera, json.dumps(native.to_json_dict(), indent=4) + "\n"


@dataclass(frozen=True)
class _Drive:
    """What every frame of one run is written with; ``seed`` with the frame's index seeds the frame's draws, so
    a frame is the same whatever the frames before it drew."""

    out: Path
    split: str
    city: str
    camera: CameraModel
    camera_json: str
    tile: MapTile
    noise: GpsNoise
    seed: int

    def write_frame(self, index: int, pose: Pose2D, width: float, spec: ErrorSpec) -> SynthFrame:
        """Ray-cast frame ``index`` at ``pose``, inject ``spec``'s error into its prediction, write its files
        and its noisy fix; returns its truth."""
        name = f"{self.city}_{index:06d}_{FRAME_NUMBER}"
        rng = np.random.default_rng([self.seed, index])
        raster = GroundRaster(self.tile, pose.x, pose.y)
        cars = place_parked_cars(self.tile, pose, rng)
        frame = render(self.camera, raster, cars, pose, rng)
        prediction, error = inject_error(
            self.camera, frame, raster, pose, spec.kind, rng, patch_m=(spec.length_m, spec.width_m)
        )
        pred_rel = write_images(self.out, self.split, self.city, name, frame, prediction, self.camera_json)
        drawn = write_fix(self.out, self.split, self.city, name, self.tile, pose, self.noise, rng)
        return truth_entry(name, self.split, self.city, self.tile, pose, drawn, width, len(cars), pred_rel, spec, error)


def _check_options(
    frames: int, gps_noise_m: float, heading_noise_deg: float, split: str, errors: str | list[ErrorSpec]
) -> list[ErrorSpec]:
    """The error schedule; ConfigError for options no dataset can be made with."""
    schedule = parse_errors(errors) if isinstance(errors, str) else list(errors)
    if not schedule:
        raise ConfigError("the error schedule is empty")
    if frames < 1:
        raise ParameterError("frames", f"must be at least 1, got {frames}")
    if (
        gps_noise_m < 0
        or heading_noise_deg < 0
        or not (math.isfinite(gps_noise_m) and math.isfinite(heading_noise_deg))
    ):
        raise ConfigError("noise levels must be finite and non-negative")
    if not re.fullmatch(r"[a-z][a-z0-9_]*", split):
        raise ConfigError(f"split must be a lower-case folder name like val or train, not {split!r}")
    return schedule


def _world(
    out: Path, map_path: Path, map_format: str, map_error: MapDistortion, world_seed: int
) -> tuple[MapTile, np.ndarray, Path]:
    """The world's tile, the ways the map lacks, and the map to validate against (written when it lacks some)."""
    source = open_map(map_path, map_format=map_format)
    if map_error.unmapped_service > 0 and not isinstance(source, OsmRoadSource):
        raise ConfigError(f"{map_path}: unmapped service roads need an OpenStreetMap file (its ways are left out)")
    tile, unmapped = world_tile(source, map_error, np.random.default_rng([world_seed, 1 << 20]))
    if map_error.unmapped_service > 0:
        map_path = write_map_without(map_path, out / ERROR_MAP_FILE, unmapped)
    return tile, unmapped, map_path
