"""Hand-made Lanelet2 maps for the tests, written as JOSM writes them, and the real map read independently.

:class:`LaneletMap` holds nodes in local metres (converted to lat/lon in a frame
at :data:`ORIGIN`), ways and ``type=lanelet`` relations, and writes OSM XML.
:func:`two_lane_road` is the map most tests use: its road area is known by hand.
:func:`reference_lanelets` reads a real Lanelet2 file with the standard library
alone (no Lanelet2, no mapval), to check the reader's figures against.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import shapely

from mapval_ros.geo import LocalFrame

#: Karlsruhe, where the Lanelet2 example map is.
ORIGIN = (49.0, 8.4)
DRIVABLE = ("road", "highway", "bus_lane", "play_street", "emergency_lane")
ROAD_LENGTH_M = 200.0
LANE_WIDTH_M = 3.5
CROSSING_WIDTH_M = 4.0
CROSSING_HALF_LENGTH_M = 20.0
#: Two 3.5 m lanes over 200 m, and a 4 m crossing road 40 m long that overlaps them over its 7 m middle.
TWO_LANE_AREA_M2 = (
    ROAD_LENGTH_M * 2 * LANE_WIDTH_M
    + 2 * CROSSING_HALF_LENGTH_M * CROSSING_WIDTH_M
    - 2 * LANE_WIDTH_M * CROSSING_WIDTH_M
)
#: The 1.5 m bicycle lane beside them adds its area outside the crossing, which runs over it too.
BICYCLE_LANE_AREA_M2 = (ROAD_LENGTH_M - CROSSING_WIDTH_M) * 1.5


@dataclass
class LaneletMap:
    nodes: dict[int, tuple[float, float]] = field(default_factory=dict)
    node_tags: dict[int, dict[str, str]] = field(default_factory=dict)
    node_attrs: dict[int, dict[str, str]] = field(default_factory=dict)
    ways: dict[int, list[int]] = field(default_factory=dict)
    relations: dict[int, tuple[list[tuple[str, str, int]], dict[str, str]]] = field(default_factory=dict)
    relation_attrs: dict[int, dict[str, str]] = field(default_factory=dict)
    _next: int = 1000

    def line(self, points: list[tuple[float, float]]) -> int:
        """A way through new nodes at ``points`` (local metres); its id."""
        ids = []
        for p in points:
            self._next += 1
            self.nodes[self._next] = p
            ids.append(self._next)
        self._next += 1
        self.ways[self._next] = ids
        return self._next

    def lanelet(self, left: int, right: int, subtype: str | None = "road", relation_id: int | None = None) -> int:
        self._next += 1
        rid = relation_id or self._next
        tags = {"type": "lanelet", "location": "urban", "one_way": "yes"}
        if subtype is not None:
            tags["subtype"] = subtype
        self.relations[rid] = ([("way", "left", left), ("way", "right", right)], tags)
        return rid

    def lonlat(self, node: int) -> tuple[float, float]:
        lat, lon = LocalFrame(*ORIGIN).to_geodetic(*self.nodes[node])
        return float(lon), float(lat)

    def xml(self, quote: str = "'", tag_order: str = "kv") -> str:
        frame = LocalFrame(*ORIGIN)

        def attr(value: object) -> str:
            return quoteattr(str(value)) if quote == '"' else "'" + str(value).replace("'", "&apos;") + "'"

        def tag(k: str, v: str) -> str:
            pair = f"k={attr(k)} v={attr(v)}" if tag_order == "kv" else f"v={attr(v)} k={attr(k)}"
            return f"    <tag {pair} />"

        out = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='JOSM'>"]
        for nid, (x, y) in self.nodes.items():
            lat, lon = (float(v) for v in frame.to_geodetic(x, y))
            attrs = {"id": nid, "visible": "true", "version": "1", "lat": f"{lat:.11f}", "lon": f"{lon:.11f}"}
            attrs.update(self.node_attrs.get(nid, {}))
            head = " ".join(f"{k}={attr(v)}" for k, v in attrs.items() if v is not None)
            tags = self.node_tags.get(nid, {})
            if tags:
                out += [f"  <node {head}>", *(tag(k, v) for k, v in tags.items()), "  </node>"]
            else:
                out.append(f"  <node {head} />")
        for wid, refs in self.ways.items():
            out.append(f"  <way id={attr(wid)} visible='true' version='1'>")
            out += [f"    <nd ref={attr(r)} />" for r in refs]
            out += [tag("type", "line_thin"), tag("subtype", "solid"), "  </way>"]
        for rid, (members, tags) in self.relations.items():
            extra = "".join(f" {k}={attr(v)}" for k, v in self.relation_attrs.get(rid, {}).items())
            out.append(f"  <relation id={attr(rid)}{extra} visible='true' version='1'>")
            out += [f"    <member type={attr(t)} ref={attr(r)} role={attr(role)} />" for t, role, r in members]
            out += [tag(k, v) for k, v in tags.items()]
            out.append("  </relation>")
        out.append("</osm>")
        return "\n".join(out) + "\n"

    def write(self, path: Path, **kwargs) -> Path:
        path.write_text(self.xml(**kwargs), encoding="utf-8")
        return path


@dataclass
class TwoLaneRoad:
    map: LaneletMap
    east: int
    west: int
    crossing: int
    bicycle: int


def two_lane_road() -> TwoLaneRoad:
    """Two lanes along x (0..200 m; y 0..3.5 eastbound, -3.5..0 westbound), a 4 m road crossing them at
    x = 100 (y -20..20), and a 1.5 m bicycle lane beside them (y 3.5..5). Bounds have a vertex every 50 m;
    the westbound lane's bounds are drawn east to west, the crossing's right bound the other way round
    (Lanelet2 aligns a lanelet's bounds)."""
    m = LaneletMap()
    xs = [0.0, 50.0, 100.0, 150.0, 200.0]
    north = m.line([(x, LANE_WIDTH_M) for x in xs])
    middle = m.line([(x, 0.0) for x in xs])
    south = m.line([(x, -LANE_WIDTH_M) for x in reversed(xs)])
    middle_back = m.line([(x, 0.0) for x in reversed(xs)])
    kerb = m.line([(x, LANE_WIDTH_M + 1.5) for x in xs])
    north_again = m.line([(x, LANE_WIDTH_M) for x in xs])
    h, c = CROSSING_HALF_LENGTH_M, 0.5 * CROSSING_WIDTH_M
    crossing_left = m.line([(100.0 - c, -h), (100.0 - c, 0.0), (100.0 - c, h)])
    crossing_right = m.line([(100.0 + c, h), (100.0 + c, 0.0), (100.0 + c, -h)])
    return TwoLaneRoad(
        m,
        east=m.lanelet(north, middle),
        west=m.lanelet(south, middle_back),
        crossing=m.lanelet(crossing_left, crossing_right),
        bicycle=m.lanelet(kerb, north_again, subtype="bicycle_lane"),
    )


def rectangle(x0: float, y0: float, x1: float, y1: float) -> shapely.Polygon:
    return shapely.box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))


@dataclass(frozen=True)
class ReferenceLanelet:
    id: int
    subtype: str | None
    polygon: shapely.Polygon  # lon/lat
    node_lonlat: tuple[tuple[float, float], ...]


def reference_lanelets(path: Path) -> list[ReferenceLanelet]:
    """Every ``type=lanelet`` relation of an OSM XML file, its polygon from lat/lon: left bound, then the right
    bound reversed, the right bound first turned round where its start is nearer the left bound's end."""
    root = ET.parse(path).getroot()
    nodes = {
        int(n.get("id")): (float(n.get("lon")), float(n.get("lat")))
        for n in root.iter("node")
        if n.get("action") != "delete"
    }
    ways = {
        int(w.get("id")): [int(nd.get("ref")) for nd in w.iter("nd")]
        for w in root.iter("way")
        if w.get("action") != "delete"
    }
    out = []
    for rel in root.iter("relation"):
        tags = {t.get("k"): t.get("v") for t in rel.iter("tag")}
        if tags.get("type") != "lanelet" or rel.get("action") == "delete":
            continue
        roles = {m.get("role"): int(m.get("ref")) for m in rel.iter("member")}
        left = [nodes[i] for i in ways[roles["left"]]]
        right = [nodes[i] for i in ways[roles["right"]]]
        if math.dist(left[0], right[-1]) + math.dist(left[-1], right[0]) < math.dist(left[0], right[0]) + math.dist(
            left[-1], right[-1]
        ):
            right = right[::-1]
        ring = left + right[::-1]
        out.append(ReferenceLanelet(int(rel.get("id")), tags.get("subtype"), shapely.Polygon(ring), tuple(ring)))
    return out
