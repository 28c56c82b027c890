"""Read a Lanelet2 HD map (``.osm``) with the Lanelet2 library into :class:`RoadArrays`.

Each lanelet whose ``subtype`` is drivable (``lanelet_subtypes`` in
``config/roads.yaml``) becomes one road piece: the lanelet id is its way id, the
subtype its class, its own surface the polygon of the left bound followed by the
reversed right bound (Lanelet2 has aligned the two), its centreline Lanelet2's
(a mapped one where the relation has it: what localization walks along and
synth drives on), its width the polygon's area over the centreline's length,
and its name the lanelet's ``name`` (or ``ref``) attribute where it has one
(most maps have none: a lanelet is then known by its id).

Where a node is: its ``lat``/``lon``. That is a node's position in the OSM
format and what Lanelet2's own reader projects; ``local_x``/``local_y`` (written
by Autoware's tools) are metres from an origin that is not in the file (an MGRS
grid square, or a ``map_projector_info`` kept beside it), so they cannot be put
on the earth from the file alone, and a GPS fix is lat/lon; ``ele`` is height,
and the validation lives on the ground plane. Lanelet2 projects with UTM (the
zone of the file's first node); every point goes back to lon/lat through the
same projector, exact to far below a millimetre, so the map layer keeps its one
representation (lon/lat, projected per tile into the tile's ``LocalFrame``).

The library is the optional ``hdmap`` extra: it is imported only when a
Lanelet2 map is read, and its absence is a one-line :class:`MapError`.
"""

from __future__ import annotations

import mmap
import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import shapely

from ..errors import MapError
from ..geo import LocalFrame
from .config import RoadConfig
from .osm_reader import ReadCounts, require_file
from .roads import RoadArrays, names_array, road_name
from .width import WidthSource

LANELET2_SUFFIX = ".osm"
INSTALL_HINT = "pip install 'mapval_ros[hdmap]' (or: pip install lanelet2)"
#: A relation tag ``type=lanelet``, with either attribute order and quote style.
_LANELET_TAG = re.compile(
    rb"""<tag\s+(?:k\s*=\s*["']type["']\s+v\s*=\s*["']lanelet["']"""
    rb"""|v\s*=\s*["']lanelet["']\s+k\s*=\s*["']type["'])"""
)
_NODE = re.compile(rb"<node\s[^>]*>")
_LAT = re.compile(rb"""\blat\s*=\s*["']([-+0-9.eE]+)["']""")
_LON = re.compile(rb"""\blon\s*=\s*["']([-+0-9.eE]+)["']""")
#: Lanelet2 reads a node without lat/lon as (0, 0): such a point has no position.
_NO_POSITION_DEG = 1e-7


def _mapped(path: Path) -> mmap.mmap | None:
    """The file memory-mapped read-only, or None when it is empty."""
    try:
        with path.open("rb") as f:
            if path.stat().st_size == 0:
                return None
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as exc:
        raise MapError(f"{path}: cannot read: {exc}") from exc


def is_lanelet2_map(path: Path) -> bool:
    """True for a plain ``.osm`` file that holds a ``type=lanelet`` relation tag.

    A byte search for "lanelet", each hit checked against the tag pattern: cheap
    even on a city's OSM extract (relations come last, so a Lanelet2 map is read to
    its end).
    """
    if not path.name.lower().endswith(LANELET2_SUFFIX):
        return False
    data = _mapped(path)
    if data is None:
        return False
    with data:
        hit = data.find(b"lanelet")
        while hit >= 0:
            window = data[max(0, hit - 64) : hit + 64]
            if _LANELET_TAG.search(window):
                return True
            hit = data.find(b"lanelet", hit + 1)
    return False


def _first_node_position(path: Path, data: mmap.mmap) -> tuple[float, float]:
    """(lat, lon) of the first node with a usable position: the origin that picks the UTM zone."""
    for match in _NODE.finditer(data):
        lat, lon = _LAT.search(match.group(0)), _LON.search(match.group(0))
        try:
            position = (float(lat.group(1)), float(lon.group(1))) if lat and lon else None
        except ValueError:
            position = None
        if position is not None and abs(position[0]) <= 84.0 and abs(position[1]) <= 180.0:
            return position
    raise MapError(f"{path}: no node with a lat/lon position: not a Lanelet2 map")


def _library(path: Path) -> tuple[ModuleType, ModuleType]:
    """The lanelet2 modules, or a MapError that says how to install them."""
    try:
        import lanelet2.io
        import lanelet2.projection
    except ImportError:
        raise MapError(f"{path}: is a Lanelet2 map; reading it needs the lanelet2 package: {INSTALL_HINT}") from None
    return lanelet2.io, lanelet2.projection


def read_lanelet2(path: str | Path, config: RoadConfig) -> tuple[RoadArrays, ReadCounts]:
    """Parse a Lanelet2 map into road arrays; raises MapError for a missing, unreadable or roadless map."""
    path = Path(path)
    lanelet_map, projector, problems = _load(path)
    counts = ReadCounts(reader_errors=max(len(problems) - 1, 0))
    lanelets = _drivable_lanelets(lanelet_map, projector, config, counts)
    if not lanelets.way_id:
        detail = ", ".join(f"{k} {v}" for k, v in sorted(counts.skipped.items())) or "no lanelets at all"
        raise MapError(
            f"{path}: no lanelets of the drivable subtypes ({', '.join(config.lanelet_subtypes)}) in this "
            f"Lanelet2 map ({detail})"
        )
    surfaces, has_area, counts.polygons_repaired = _surfaces(lanelets.rings)
    keep = np.flatnonzero(has_area)
    if len(keep) == 0:
        raise MapError(
            f"{path}: none of the {len(lanelets.rings)} drivable lanelets has an area (their bounds coincide)"
        )
    if len(keep) < len(has_area):
        counts.skipped["lanelet_without_area"] += len(has_area) - len(keep)
    roads = _road_arrays(lanelets, surfaces, keep, config)
    counts.road_lanelets = len(keep)
    counts.ways_per_class = Counter(config.lanelet_subtypes[c] for c in roads.highway)
    return roads, counts


def _load(path: Path) -> tuple[Any, Any, list[str]]:
    """The lanelet2 map of a ``.osm`` file, the projector it was read with (its origin the first node), and the
    reader's problems; MapError for a file lanelet2 cannot read."""
    require_file(path)
    if not path.name.endswith(LANELET2_SUFFIX):
        raise MapError(
            f"{path}: the Lanelet2 library reads maps from files named *{LANELET2_SUFFIX} (plain XML); "
            "rename or decompress it"
        )
    data = _mapped(path)
    if data is None:
        raise MapError(f"{path}: file is empty")
    with data:
        lat0, lon0 = _first_node_position(path, data)
    io, projection = _library(path)
    projector = projection.UtmProjector(io.Origin(lat0, lon0))
    try:
        lanelet_map, problems = io.loadRobust(str(path), projector)
    except RuntimeError as exc:
        raise MapError(
            f"{path}: not a readable Lanelet2 map (corrupt or truncated?): {' '.join(str(exc).split())}"
        ) from None
    return lanelet_map, projector, problems


@dataclass
class _Lanelets:
    """The drivable lanelets of a map, one entry each: id, subtype code, name, outline and centreline (lon/lat)."""

    way_id: list[int] = field(default_factory=list)
    highway: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    rings: list[list[tuple[float, float]]] = field(default_factory=list)
    centrelines: list[list[tuple[float, float]]] = field(default_factory=list)


def _drivable_lanelets(lanelet_map: Any, projector: Any, config: RoadConfig, counts: ReadCounts) -> _Lanelets:
    """The lanelets of the drivable subtypes with bounds, located nodes and a centreline; the others counted
    in ``counts.skipped`` by why. (lanelet2's objects are untyped.)"""

    def lonlat_of(points: Iterable[Any]) -> list[tuple[float, float]]:
        gps = [projector.reverse(p.basicPoint()) for p in points]
        return [(g.lon, g.lat) for g in gps]

    located = list(lanelet_map.pointLayer)
    position = dict(zip((p.id for p in located), lonlat_of(located), strict=True))
    code = {s: i for i, s in enumerate(config.lanelet_subtypes)}
    found = _Lanelets()
    for lanelet in lanelet_map.laneletLayer:
        attributes = lanelet.attributes
        subtype = attributes["subtype"] if "subtype" in attributes else None
        if subtype not in code:
            counts.skipped[f"subtype_{subtype}" if subtype is not None else "lanelet_without_subtype"] += 1
            continue
        bounds = [p.id for p in lanelet.leftBound], [p.id for p in lanelet.rightBound]
        if min(len(bounds[0]), len(bounds[1])) < 2:
            counts.skipped["lanelet_without_bounds"] += 1
            continue
        ring = bounds[0] + bounds[1][::-1]
        points = [position[i] for i in ring if i in position]
        if len(points) < len(ring) or any(
            abs(p[0]) < _NO_POSITION_DEG and abs(p[1]) < _NO_POSITION_DEG for p in points
        ):
            counts.skipped["lanelet_with_unlocated_nodes"] += 1
            continue
        try:
            centre = lonlat_of(lanelet.centerline)
        except RuntimeError:
            centre = []
        if len(centre) < 2:
            counts.skipped["lanelet_without_centreline"] += 1
            continue
        found.way_id.append(lanelet.id)
        found.names.append(road_name(*(attributes[k] if k in attributes else None for k in ("name", "ref"))))
        found.highway.append(code[subtype])
        found.rings.append(points)
        found.centrelines.append(centre)
    return found


def _road_arrays(lanelets: _Lanelets, surfaces: np.ndarray, keep: np.ndarray, config: RoadConfig) -> RoadArrays:
    """The road arrays of the lanelets ``keep`` selects: centrelines as pieces, outlines as surfaces."""
    centrelines = [lanelets.centrelines[i] for i in keep]
    lengths = np.array([len(c) for c in centrelines], dtype=np.int64)
    offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    lonlat = np.array([p for c in centrelines for p in c], dtype=np.float64).reshape(-1, 2)
    surface_wkb = np.empty(len(keep), dtype=object)
    surface_wkb[:] = list(shapely.to_wkb(surfaces[keep]))
    return RoadArrays(
        classes=config.lanelet_subtypes,
        way_id=np.asarray(lanelets.way_id, dtype=np.int64)[keep],
        highway=np.asarray(lanelets.highway, dtype=np.int16)[keep],
        width=_mean_widths(surfaces[keep], lonlat, offsets),
        width_source=np.full(len(keep), int(WidthSource.BOUNDS), dtype=np.int8),
        joins=np.zeros(len(keep), dtype=np.uint8),
        offsets=offsets,
        lonlat=lonlat,
        area_id=np.zeros(0, dtype=np.int64),
        area_highway=np.zeros(0, dtype=np.int16),
        area_wkb=np.zeros(0, dtype=object),
        surface_wkb=surface_wkb,
        name=names_array([lanelets.names[i] for i in keep]),
        area_name=np.zeros(0, dtype=object),
    )


def _surfaces(rings: list[list[tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray, int]:
    """The lanelet polygons (lon/lat), made valid where a bound crosses the other; which have an area; repairs."""
    coords = np.array([p for ring in rings for p in ring], dtype=np.float64)
    index = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    polygons = shapely.polygons(shapely.linearrings(coords, indices=index))
    invalid = np.flatnonzero(~shapely.is_valid(polygons))
    for i in invalid:
        parts = shapely.get_parts(shapely.make_valid(polygons[i]))
        polygons[i] = shapely.union_all(parts[shapely.get_type_id(parts) == shapely.GeometryType.POLYGON])
    has_area = shapely.area(polygons) > 0.0
    return polygons, has_area, int(len(invalid))


def _mean_widths(surfaces: np.ndarray, lonlat: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Surface area over centreline length per lanelet, in metres of a frame at the map's centre."""
    lo, hi = lonlat.min(axis=0), lonlat.max(axis=0)
    frame = LocalFrame(0.5 * (lo[1] + hi[1]), 0.5 * (lo[0] + hi[0]))

    def project(ll: np.ndarray) -> np.ndarray:
        return np.column_stack(frame.to_local(ll[:, 1], ll[:, 0]))

    area = shapely.area(shapely.transform(surfaces, project))
    xy = project(lonlat)
    step = np.hypot(*np.diff(xy, axis=0).T)
    step[offsets[1:-1] - 1] = 0.0
    length = np.add.reduceat(np.append(step, 0.0), offsets[:-1])
    return np.where(length > 0, area / np.maximum(length, 1e-9), 0.0)
