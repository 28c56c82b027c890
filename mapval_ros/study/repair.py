"""The study's map repair: the given map as the drive's ground truth saw it, written to ``repaired.osm``.

From the studied frames' records (their corrected poses) and their ground
truth's BEV road and ground cells (warped by the study's first pass,
:class:`~.frame.FrameViews`, or here for a frame it did not compute): the
joint fit of the ways' offsets, widths and the poses (:mod:`.repair_fit`, which
says why the two are fitted together and how the drive is anchored), the roads
the map lacks (:mod:`.repair_added`), and the edits of the map file
(:mod:`.repair_edits`). Outputs, each written whole or not at all:
``repaired.osm`` (JOSM's conventions, :mod:`~mapval_ros.map.osm_writer`),
``map_changes.csv`` and ``map_changes.geojson`` (one row / feature per changed
or added way) and ``map_repair.png``; and per fold of the frames the map
repaired from the other folds, which the study judges that fold on (:data:`FOLDS`).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..dataset import FrameRef, check_frame, read_label_png, read_vehicle
from ..dataset.atomic_output import AtomicOutput
from ..dataset.caches import ValidatorCache
from ..geo import GeoPose, LocalFrame, grow_box
from ..map import OsmRoadSource, open_map
from ..map.lanelet_reader import is_lanelet2_map
from ..map.osm_reader import is_osm_path
from ..map.osm_writer import MapEdits, write_edited_osm
from ..validation.metrics import GROUND_CELL, BevFrame
from ..validation.roi import Roi
from .config import StudyConfig
from .frame import FrameViews
from .record import FrameRecord
from .repair_added import find_added, placed
from .repair_edits import WayChange, WayNodes, build_edits
from .repair_fit import FrameCells, Profiles, Ways
from .repair_measure import DriveCells
from .repair_plot import draw_repair
from .repair_solve import JointFit, fit_jointly

REPAIRED_MAP = "repaired.osm"
#: Where the frames are studied again, each fold on the map repaired from the others (``repaired/<fold>/``).
REPAIRED_DIR = "repaired"
#: The studied frames are judged again in this many folds (fewer with fewer frames), each on the map repaired from the
#: other folds: a frame judged on a map fitted to its own ground truth would flatter the thresholds learnt from it,
#: which later drives, over roads the repair never saw, do not meet. The more folds, the more of the drive each
#: held-out map is learnt from, as ``repaired.osm`` is for a later drive: with two, a way seen by two frames stays
#: unrepaired for both half the time (docs/study.md, *Map repair*, measured at 2, 5 and 10). Folds are contiguous
#: in name order, so a sequence's neighbouring frames (which see the frame's own roads) stay together but at a
#: fold's edge; not whole sequences in turn, as the thresholds' cross-validation deals them
#: (:func:`~.calibration.folds_of`): a drive of one sequence would have no map to be judged on.
FOLDS = 5
CHANGES_CSV = "map_changes.csv"
CHANGES_GEOJSON = "map_changes.geojson"
FIGURE = "map_repair.png"
CHANGE_FIELDS = (
    "way_id",
    "name",
    "highway",
    "change",
    "width_before_m",
    "width_after_m",
    "offset_m",
    "offset_sigma_m",
    "frames",
    "residual_m",
)


@dataclass(frozen=True)
class Fold:
    """Frames judged again on a map repaired without them: their folder (its ``repaired.osm``) and names."""

    folder: Path
    frames: frozenset[str]


@dataclass(frozen=True)
class Repair:
    """What the repair did: the repaired map, the changed and added ways, the frames it learnt from and those placed
    well enough to add roads (:func:`~.repair_added.placed`), the fitted ways, the GPS's σ, the folds."""

    path: Path
    changes: list[WayChange]
    frames: int
    frames_placed: int
    fitted_ways: int
    gps_sigma_m: float
    gps_sigma_given: bool
    folds: list[Fold]

    @property
    def added(self) -> int:
        return sum(1 for c in self.changes if c.change == "added")

    def line(self) -> str:
        """The repair as the study's last output line says it."""
        return f"map repaired: {len(self.changes) - self.added} ways changed, {self.added} added → {self.path}"

    def summary(self) -> dict[str, object]:
        return {
            "map": str(self.path),
            "frames": self.frames,
            "frames_placed": self.frames_placed,
            "ways_fitted": self.fitted_ways,
            "ways_changed": len(self.changes) - self.added,
            "ways_added": self.added,
            "gps_sigma_m": self.gps_sigma_m,
            "gps_sigma_given": self.gps_sigma_given,
            "folds": len(self.folds),
        }


def why_not(config: StudyConfig) -> str | None:
    """Why the study's map cannot be repaired, or None: the repair rewrites one OpenStreetMap file."""
    if len(config.maps) != 1:
        return f"the map repair rewrites one map, not {len(config.maps)}"
    path = config.maps[0]
    lanelets = config.map_format == "lanelet2" or (config.map_format == "auto" and is_lanelet2_map(path))
    if not is_osm_path(path) or lanelets:
        return f"{path} is no OpenStreetMap file (the repair writes one)"
    return None


def _truth(validators: ValidatorCache, ref: FrameRef, views: FrameViews | None) -> tuple[BevFrame, GeoPose | None]:
    """The frame's ground truth in the BEV and its vehicle JSON's pose (None without one): from the first pass's
    ``views`` when it has them (a resumed frame has none), else decoded and warped here."""
    if views is not None:
        gps = views.gps  # held when the first pass corrected the poses; with --poses, read here
        if gps is None and ref.vehicle is not None:
            gps = read_vehicle(ref.vehicle).pose
        return views.truth_bev(validators), gps
    check = check_frame(ref, vehicle=ref.vehicle is not None)
    assert ref.label_ids is not None  # a studied frame has its ground truth
    labels = read_label_png(ref.label_ids, "labelIds")
    bev = validators.get(check.camera, (labels.shape[1], labels.shape[0])).bev_frame(labels)
    return bev, check.vehicle.pose if check.vehicle is not None else None


def _cells(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    records: list[FrameRecord],
    views: Mapping[str, FrameViews],
    frame: LocalFrame,
) -> list[FrameCells]:
    roi = Roi.from_mask(config.roi) if config.roi is not None else None
    validators = ValidatorCache(config.grid, roi, config.occluders)
    by_name = {f.name: f for f in frames}
    x, y = (np.ascontiguousarray(a) for a in config.grid.centres())
    out = []
    for record in records:
        ref = by_name[record.frame]
        bev, vehicle = _truth(validators, ref, views.get(ref.name))
        ground = bev.classes == GROUND_CELL
        pose = GeoPose.from_compass(record.number("lat"), record.number("lon"), record.number("heading_deg"))
        # Precise poses are their own fixes (:mod:`.repair_solve`); else the vehicle JSON's GPS is.
        gps = vehicle if vehicle is not None and config.pose_sigma is None else pose
        px, py = frame.to_local(pose.lat, pose.lon)
        gx, gy = frame.to_local(gps.lat, gps.lon)
        out.append(
            FrameCells(
                ref.name,
                np.column_stack([x[bev.road], y[bev.road]]),
                np.column_stack([x[ground], y[ground]]),
                (float(px), float(py), pose.yaw),
                (float(gx), float(gy), gps.yaw),
                config.grid.cell,
            )
        )
    return out


@dataclass(frozen=True)
class _Learnt:
    """What every repair of one study shares: the drive's frame, the ways near it and their nodes in the map file,
    the road areas, the frames' cells."""

    drive: LocalFrame
    ways: Ways
    nodes: WayNodes
    areas: shapely.Geometry | None
    cells: list[FrameCells]


def _learn(
    config: StudyConfig, frames: Sequence[FrameRef], studied: list[FrameRecord], views: Mapping[str, FrameViews]
) -> _Learnt:
    source = open_map(config.maps[0], map_format=config.map_format)
    assert isinstance(source, OsmRoadSource)  # why_not() said so
    lat0 = float(np.mean([r.number("lat") for r in studied]))
    lon0 = float(np.mean([r.number("lon") for r in studied]))
    drive = LocalFrame(lat0, lon0)
    cells = _cells(config, frames, studied, views, drive)
    reach = max((math.hypot(c.pose[0], c.pose[1]) for c in cells), default=0.0)
    roads = source.candidates(grow_box((lon0, lat0, lon0, lat0), reach + config.grid.reach_m + 100.0))
    own = roads.has_surface
    roads = roads.subset(np.flatnonzero(~own), np.arange(roads.n_areas))
    areas = None
    if roads.n_areas:
        polygons = shapely.from_wkb(roads.area_wkb)
        local = shapely.transform(polygons, lambda ll: np.column_stack(drive.to_local(ll[:, 1], ll[:, 0])))
        areas = shapely.union_all(local)
    ways = Ways.from_roads(roads, drive)
    return _Learnt(drive, ways, WayNodes.read(config.maps[0], {int(i) for i in ways.ids}), areas, cells)


def _edits(
    config: StudyConfig, learnt: _Learnt, cells: list[FrameCells], drive: DriveCells, first_pass: Profiles | None
) -> tuple[JointFit, MapEdits, list[WayChange]]:
    """Fit ``cells`` (``drive`` them put together for the measurements, their ``first_pass`` if measured already):
    the fit, the map's edits and the changes."""
    fit = fit_jointly(cells, learnt.ways, first_pass, config.pose_sigma, drive)
    added = find_added(cells, fit, learnt.ways, learnt.areas)
    edits, changes = build_edits(learnt.nodes, learnt.drive, learnt.ways, fit.ways, added)
    return fit, edits, changes


def _write_maps(source: Path, maps: list[tuple[MapEdits, Path]]) -> None:
    """The repaired maps, in one read of the ``source`` map (most of its objects are the same in each)."""
    with ExitStack() as stack:
        outputs = [(edits, stack.enter_context(AtomicOutput(path, newline=None))) for edits, path in maps]
        write_edited_osm(source, [(edits, osm.file) for edits, osm in outputs])
        for _, osm in outputs:
            osm.commit()


def repair_map(
    config: StudyConfig,
    frames: Sequence[FrameRef],
    records: list[FrameRecord],
    views: Mapping[str, FrameViews],
    out: Path,
) -> Repair:
    """Learn the map's errors from the studied ``records`` (their ground truth from the study's ``views`` where it
    has them); write the repaired map and its change lists to ``out``, and the maps the folds are judged on
    (:data:`FOLDS`) to ``out/repaired/<fold>/``."""
    studied = sorted((r for r in records if r.studied), key=lambda r: r.frame)
    learnt = _learn(config, frames, studied, views)
    drive = DriveCells.of(learnt.cells)
    fit, edits, changes = _edits(config, learnt, learnt.cells, drive, None)
    maps = [(edits, out / REPAIRED_MAP)]
    folds = []
    for k, held_out in enumerate(np.array_split(np.arange(len(studied)), min(FOLDS, len(studied)))):
        others = np.setdiff1d(np.arange(len(studied)), held_out)
        folder = out / REPAIRED_DIR / str(k + 1)
        folder.mkdir(parents=True, exist_ok=True)
        first_pass = fit.first_pass.of_frames(others, len(studied))
        fold = drive.without(int(held_out[0]), int(held_out[-1]) + 1)
        maps.append(
            (_edits(config, learnt, [learnt.cells[i] for i in others], fold, first_pass)[1], folder / REPAIRED_MAP)
        )
        # The frames not studied (dropped, unusable) go with the first fold: they are set aside again on any map.
        rest = {r.frame for r in records if not r.studied} if k == 0 else set()
        folds.append(Fold(folder, frozenset(studied[i].frame for i in held_out) | rest))
    _write_maps(config.maps[0], maps)
    _write_csv(changes, out / CHANGES_CSV)
    _write_geojson(changes, out / CHANGES_GEOJSON)
    draw_repair(learnt.drive, learnt.ways, fit, changes, learnt.cells, config.grid, out / FIGURE)
    fitted = int(fit.ways.fitted.sum())
    given = config.pose_sigma is not None
    n_placed = int(placed(fit).sum())
    return Repair(out / REPAIRED_MAP, changes, len(learnt.cells), n_placed, fitted, fit.gps_sigma_m, given, folds)


def change_row(change: WayChange) -> dict[str, object]:
    def number(v: float, digits: int) -> object:
        return round(v, digits) if math.isfinite(v) else None

    return {
        "way_id": change.way_id,
        "name": change.name,
        "highway": change.highway,
        "change": change.change,
        "width_before_m": number(change.width_before_m, 2),
        "width_after_m": number(change.width_after_m, 2),
        "offset_m": number(change.offset_m, 3),
        "offset_sigma_m": number(change.offset_sigma_m, 3),
        "frames": change.frames,
        "residual_m": number(change.residual_m, 3),
    }


def _write_csv(changes: list[WayChange], path: Path) -> None:
    with AtomicOutput(path) as out:
        writer = csv.DictWriter(out.file, fieldnames=CHANGE_FIELDS)
        writer.writeheader()
        for change in changes:
            writer.writerow({k: "" if v is None else v for k, v in change_row(change).items()})
        out.commit()


def _write_geojson(changes: list[WayChange], path: Path) -> None:
    """The changed ways' new centrelines (lon, lat: RFC 7946) with the CSV's columns as properties."""
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [[round(a, 8), round(b, 8)] for a, b in c.lonlat]},
            "properties": change_row(c),
        }
        for c in changes
        if len(c.lonlat) >= 2
    ]
    with AtomicOutput(path) as out:
        json.dump({"type": "FeatureCollection", "features": features}, out.file, indent=1)
        out.file.write("\n")
        out.commit()
