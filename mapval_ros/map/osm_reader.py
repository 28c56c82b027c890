"""Read an OSM file (XML, PBF, gzip/bzip2 XML) once with pyosmium into :class:`RoadArrays`.

One streaming pass with node locations and pyosmium's area assembler (closed
ways and multipolygon relations). Only objects with a ``highway`` or
``area:highway`` key reach Python. Ways cut by the extract border (nodes without
a location) are split at the gaps into pieces; every decision is counted in
:class:`ReadCounts`, which ``mapval map info`` reports.

That pass needs a file sorted by type and id, with positive ids, each object
once. A file that is not (an OSM website export, a JOSM file, a joined file) is
first rewritten into that form (:mod:`.osm_rewrite`) and read the same way, so
it gives the roads a sorted copy of it gives. An XML file is scanned for that
up front; in any format the pass itself notices ways out of order, negative ids,
a road way seen twice and nodes after ways (a tagged node after a way, or no
road way with its node locations), and starts over on the rewritten file.
"""

from __future__ import annotations

import tempfile
from array import array
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import osmium

from ..errors import MapError
from .config import RoadConfig
from .osm_rewrite import RewriteCounts, is_xml_path, rewrite, scan_xml, unreadable
from .roads import JOIN_END, JOIN_START, RoadArrays, names_array, road_name
from .width import WidthSource, way_width

OSM_SUFFIXES = (".osm", ".osm.pbf", ".pbf", ".osm.gz", ".osm.bz2")
#: libosmium's coordinate of a node location it never saw (a node missing from the file).
_UNDEFINED = osmium.osm.Location().x
#: What libosmium raises for a file it cannot parse (besides its own InvalidLocationError).
_PARSE_ERRORS = (RuntimeError, ValueError, OverflowError, IndexError, osmium.InvalidLocationError)


@dataclass
class ReadCounts:
    """What the reader kept and left out, and why."""

    road_ways: int = 0
    ways_per_class: Counter[str] = field(default_factory=Counter)
    width_tag: int = 0
    width_tag_rejected: int = 0
    lane_widths: int = 0
    lanes: int = 0
    lanes_tag_rejected: int = 0
    ways_cut: int = 0
    #: Road nodes with a coordinate outside ±90° / ±180°: left out, their ways cut there.
    coordinates_rejected: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    areas_per_class: Counter[str] = field(default_factory=Counter)
    #: Set when the file was read through a sorted copy (:mod:`.osm_rewrite`).
    rewritten: RewriteCounts | None = None
    #: A Lanelet2 map (:mod:`.lanelet_reader`): its road lanelets (then ``road_ways`` is 0 and
    #: ``ways_per_class`` counts lanelets per subtype), the problems the Lanelet2 library reported
    #: while reading, and the self-intersecting lanelet polygons that were made valid.
    road_lanelets: int = 0
    reader_errors: int = 0
    polygons_repaired: int = 0


class _NeedsRewrite(MapError):
    """The file breaks an assumption of the fast pass; raised to start over on a rewritten copy."""


def is_osm_path(path: Path) -> bool:
    return path.name.lower().endswith(OSM_SUFFIXES)


def require_file(path: Path) -> None:
    """Raise MapError for a path that is not a file a map can be read from, saying what it is."""
    if path.is_dir():
        raise MapError(f"{path}: is a directory, not a map file")
    if not path.exists():
        raise MapError(f"{path}: no such file")
    if not path.is_file():
        raise MapError(f"{path}: not a regular file")


def _excluded(tags: osmium.osm.TagList, config: RoadConfig) -> str | None:
    """The reason to leave a road out (tunnel, negative layer), or None."""
    tunnel = tags.get("tunnel")
    if tunnel is not None and tunnel not in config.tunnel_values_kept:
        return "tunnel"
    if config.skip_negative_layer:
        layer = (tags.get("layer") or "0").strip()
        try:
            if int(layer) < 0:
                return "negative_layer"
        except ValueError:
            pass
    return None


class _Collector:
    """Accumulates pieces and areas in compact arrays while pyosmium streams the file."""

    def __init__(self, config: RoadConfig) -> None:
        self.config = config
        self.class_code = {c: i for i, c in enumerate(config.road_classes)}
        self.counts = ReadCounts()
        self.way_id = array("q")
        self.highway = array("h")
        self.width = array("d")
        self.width_source = array("b")
        self.lengths = array("q")
        self.lon = array("d")
        self.lat = array("d")
        self.refs = array("q")
        self.area_id = array("q")
        self.area_highway = array("h")
        self.area_wkb: list[bytes] = []
        self.name: list[str] = []
        self.area_name: list[str] = []
        self.wkb = osmium.geom.WKBFactory()
        self.seen_ways: set[int] = set()

    def way(self, w: osmium.osm.Way) -> None:
        tags = w.tags
        highway = tags.get("highway")
        if highway is None:
            return
        counts = self.counts
        code = self.class_code.get(highway)
        if code is None:
            counts.skipped["not_a_road_class"] += 1
            return
        reason = _excluded(tags, self.config)
        if reason:
            counts.skipped[reason] += 1
            return
        if w.id < 0 or w.id in self.seen_ways:
            raise _NeedsRewrite(f"way {w.id}: a new or repeated id")
        self.seen_ways.add(w.id)
        nodes = w.nodes
        if len(nodes) < 2:
            counts.skipped["fewer_than_2_nodes"] += 1
            return
        if tags.get("area") == "yes" and nodes[0].ref == nodes[-1].ref:
            return  # a road area: it arrives as an area object
        width, source, rejected, lanes_rejected = way_width(tags, highway, self.config)
        n_pieces, cut = self._pieces(nodes)
        if cut:
            counts.ways_cut += 1
        if n_pieces == 0:
            counts.skipped["no_node_locations"] += 1
            return
        counts.road_ways += 1
        counts.ways_per_class[highway] += 1
        counts.width_tag_rejected += rejected
        counts.lanes_tag_rejected += lanes_rejected
        if source is WidthSource.TAG:
            counts.width_tag += 1
        elif source is WidthSource.LANE_WIDTHS:
            counts.lane_widths += 1
        elif source is WidthSource.LANES:
            counts.lanes += 1
        name = road_name(tags.get("name"), tags.get("ref"))
        self.name.extend([name] * n_pieces)
        for _ in range(n_pieces):
            self.way_id.append(w.id)
            self.highway.append(code)
            self.width.append(width)
            self.width_source.append(int(source))

    def _pieces(self, nodes: osmium.osm.WayNodeList) -> tuple[int, bool]:
        """Append the runs of located nodes (two or more, not all at one point); return (runs, was cut).

        A node the file does not hold cuts the way (the extract border); so does
        one with an impossible coordinate, which is counted apart.
        """
        runs = 0
        cut = False
        refs: list[int] = []
        lons: list[float] = []
        lats: list[float] = []
        for node in nodes:
            loc = node.location
            if loc.valid():
                refs.append(node.ref)
                lons.append(loc.lon)
                lats.append(loc.lat)
                continue
            if node.ref < 0:
                raise _NeedsRewrite(f"node {node.ref}: a new id")
            if loc.x == _UNDEFINED or loc.y == _UNDEFINED:
                cut = True
            else:
                self.counts.coordinates_rejected += 1
            runs += self._append_run(refs, lons, lats)
            refs, lons, lats = [], [], []
        runs += self._append_run(refs, lons, lats)
        return runs, cut

    def _append_run(self, refs: list[int], lons: list[float], lats: list[float]) -> int:
        if len(refs) < 2 or (min(lons) == max(lons) and min(lats) == max(lats)):
            return 0
        self.refs.extend(refs)
        self.lon.extend(lons)
        self.lat.extend(lats)
        self.lengths.append(len(refs))
        return 1

    def area(self, a: osmium.osm.Area) -> None:
        tags = a.tags
        highway = tags.get("area:highway")
        if highway is None and tags.get("area") == "yes":
            highway = tags.get("highway")
        if highway is None:
            return
        code = self.class_code.get(highway)
        if code is None:
            self.counts.skipped["area_not_a_road_class"] += 1
            return
        reason = _excluded(tags, self.config)
        if reason:
            self.counts.skipped[f"area_{reason}"] += 1
            return
        try:
            wkb = bytes.fromhex(self.wkb.create_multipolygon(a))
        except RuntimeError:
            self.counts.skipped["area_invalid_geometry"] += 1
            return
        if a.orig_id() < 0:
            raise _NeedsRewrite(f"area {a.orig_id()}: a new id")
        self.area_id.append(a.orig_id() if a.from_way() else -a.orig_id())
        self.area_highway.append(code)
        self.area_wkb.append(wkb)
        self.area_name.append(road_name(tags.get("name"), tags.get("ref")))
        self.counts.areas_per_class[highway] += 1

    def arrays(self) -> RoadArrays:
        lengths = np.frombuffer(self.lengths, dtype=np.int64)
        offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        refs = np.frombuffer(self.refs, dtype=np.int64)
        joins = np.zeros(len(lengths), dtype=np.uint8)
        if len(lengths):
            first, last = refs[offsets[:-1]], refs[offsets[1:] - 1]
            ends = np.concatenate([first, last])
            # A closed piece's closing node is not a join: GEOS buffers a closed line as a ring.
            counted = np.delete(refs, (offsets[1:] - 1)[first == last])
            unique, count = np.unique(counted, return_counts=True)
            shared = count[np.searchsorted(unique, ends)] >= 2
            joins |= np.where(shared[: len(lengths)], JOIN_START, 0).astype(np.uint8)
            joins |= np.where(shared[len(lengths) :], JOIN_END, 0).astype(np.uint8)
        wkb = np.empty(len(self.area_wkb), dtype=object)
        wkb[:] = self.area_wkb
        return RoadArrays(
            classes=self.config.road_classes,
            way_id=np.array(self.way_id, dtype=np.int64),
            highway=np.array(self.highway, dtype=np.int16),
            width=np.array(self.width, dtype=np.float64),
            width_source=np.array(self.width_source, dtype=np.int8),
            joins=joins,
            offsets=offsets,
            lonlat=np.column_stack(
                [np.frombuffer(self.lon, dtype=np.float64), np.frombuffer(self.lat, dtype=np.float64)]
            ),
            area_id=np.array(self.area_id, dtype=np.int64),
            area_highway=np.array(self.area_highway, dtype=np.int16),
            area_wkb=wkb,
            surface_wkb=np.empty(len(lengths), dtype=object),
            name=names_array(self.name),
            area_name=names_array(self.area_name),
        )


def read_osm(path: str | Path, config: RoadConfig) -> tuple[RoadArrays, ReadCounts]:
    """Parse an OSM file into road arrays; raises MapError for a missing, unreadable, truncated or roadless file."""
    path = Path(path)
    require_file(path)
    if path.stat().st_size == 0:
        raise MapError(f"{path}: file is empty")
    scan = scan_xml(path) if is_xml_path(path) else None
    if scan is None or not scan.irregular:
        try:
            return _read(path, path, config)
        except _NeedsRewrite:
            pass
    with tempfile.TemporaryDirectory(prefix="mapval-osm-") as tmp:
        copy = Path(tmp) / "sorted.osm.pbf"
        rewritten = rewrite(path, copy, scan.deleted if scan is not None else set())
        try:
            roads, counts = _read(copy, path, config)
        except _NeedsRewrite as exc:  # cannot happen for a file rewrite() wrote: say so rather than loop
            raise MapError(f"{path}: the sorted copy still has {exc}") from None
    counts.rewritten = rewritten
    return roads, counts


def _read(path: Path, source: Path, config: RoadConfig) -> tuple[RoadArrays, ReadCounts]:
    """One pass of the fast path over ``path``; errors name ``source`` (the user's file)."""
    collector = _Collector(config)
    processor = (
        osmium.FileProcessor(str(path))
        .with_locations()
        .with_areas(osmium.filter.KeyFilter("area:highway", "highway"))
        .with_filter(osmium.filter.KeyFilter("highway", "area:highway"))
    )
    ways_begun = False
    try:
        for obj in processor:
            if isinstance(obj, osmium.osm.Way):
                ways_begun = True
                collector.way(obj)
            elif isinstance(obj, osmium.osm.Area):
                collector.area(obj)
            elif ways_begun and isinstance(obj, osmium.osm.Node):
                # Only highway-tagged nodes (crossings, signals) reach here, which a town has many of: one
                # after a way means nodes after ways, whose locations the ways before them never had.
                raise _NeedsRewrite(f"node {obj.id} after the ways")
    except RuntimeError as exc:
        # libosmium's area assembler needs ways in id order, each once (its out_of_order_error).
        if "out of order" in str(exc) or "twice in input" in str(exc):
            raise _NeedsRewrite(str(exc)) from None
        raise unreadable(source, exc) from None
    except _PARSE_ERRORS as exc:
        raise unreadable(source, exc) from None
    roads = collector.arrays()
    if len(roads) == 0 and roads.n_areas == 0:
        skipped = collector.counts.skipped
        if skipped["no_node_locations"] and path == source:  # every road before its nodes: not a sorted file
            raise _NeedsRewrite("road ways without node locations")
        detail = (
            (
                f"{sum(skipped.values())} highway objects, all left out: "
                + ", ".join(f"{k} {v}" for k, v in sorted(skipped.items()))
            )
            if skipped
            else "no highway objects at all"
        )
        raise MapError(f"{source}: no roads of the configured classes in this file ({detail})")
    return roads, collector.counts
