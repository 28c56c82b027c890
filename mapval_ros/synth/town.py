"""A small town of our own as an OpenStreetMap XML file, so tests and the demo need no outside map.

The town exercises what real OSM data has: a rotated street grid whose streets
carry ``width`` tags, ``lanes`` tags or neither (the class default applies),
classes secondary/tertiary/residential/service, a one-way street, a curved road,
a side street ending in a T-junction, a roundabout, and a footway that is not
road. Streets share their junction nodes, as OSM ways do. The layout is fixed;
the seed varies the rotation, the widths, lane counts and which street is one-way,
so different seeds give different but always well-formed towns.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..geo import LocalFrame

#: Darmstadt, a Cityscapes city: the town's centre (a real-looking place; the streets are invented).
TOWN_LAT = 49.8690
TOWN_LON = 8.6420
#: Grid line offsets (m) of the streets either side of the centre, before rotation.
_GRID = (-150.0, -50.0, 50.0, 150.0)
#: The roundabout sits on the grid junction (50, 50); radius of its centre line (m).
_ROUNDABOUT_CENTER = (50.0, 50.0)
_ROUNDABOUT_RADIUS = 16.0
#: Spacing (m) of intermediate nodes on straight streets: real ways have them, and it keeps curves smooth.
_NODE_SPACING = 25.0


@dataclass
class _Builder:
    """Nodes (deduplicated by position, so crossing streets share a junction node) and ways."""

    nodes: dict[tuple[int, int], int] = field(default_factory=dict)
    coords: list[tuple[float, float]] = field(default_factory=list)
    ways: list[tuple[list[int], dict[str, str]]] = field(default_factory=list)

    def node(self, x: float, y: float) -> int:
        key = (round(x * 100), round(y * 100))
        if key not in self.nodes:
            self.coords.append((x, y))
            self.nodes[key] = len(self.coords)
        return self.nodes[key]

    def way(self, points: list[tuple[float, float]], tags: dict[str, str]) -> None:
        refs = [self.node(x, y) for x, y in points]
        refs = [r for i, r in enumerate(refs) if i == 0 or r != refs[i - 1]]
        self.ways.append((refs, tags))


def _densify(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Insert nodes every ~_NODE_SPACING metres along a polyline (keeping its vertices)."""
    out = [points[0]]
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / _NODE_SPACING))
        out.extend((x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(1, n + 1))
    return out


def _arc(cx: float, cy: float, r: float, a0: float, a1: float, step_m: float = 4.0) -> list[tuple[float, float]]:
    """Points on a circle from angle a0 to a1 (radians, CCW when a1 > a0)."""
    n = max(2, math.ceil(abs(a1 - a0) * r / step_m))
    return [(cx + r * math.cos(a), cy + r * math.sin(a)) for a in np.linspace(a0, a1, n + 1)]


#: The streets' names, given in the order the streets are laid.
_STREET_NAMES = (
    "Rheinstraße",
    "Heinrichstraße",
    "Landwehrstraße",
    "Kasinostraße",
    "Frankfurter Straße",
    "Dieburger Straße",
    "Lagerhausstraße",
    "Mathildenstraße",
    "Pankratiusstraße",
)


def town_layout(seed: int = 0) -> tuple[list[tuple[float, float]], list[tuple[list[int], dict[str, str]]]]:
    """The town in local metres before placing it on the globe: node coordinates and ways (refs, tags).

    Node ids are 1-based indices into the coordinate list. Every random draw comes
    from one generator in a fixed order, so a seed is one town.
    """
    rng = np.random.default_rng(seed)
    b = _Builder()
    _grid_streets(b, rng)
    _other_roads(b, rng)
    # Rotate the whole town about its centre, so no street is axis-aligned.
    angle = math.radians(float(rng.uniform(8.0, 28.0)))
    c, s = math.cos(angle), math.sin(angle)
    coords = [(c * x - s * y, s * x + c * y) for x, y in b.coords]
    return coords, b.ways


def _grid_streets(b: _Builder, rng: np.random.Generator) -> None:
    """The street grid, each street named and with one of the three width sources; split by the roundabout."""
    names = iter(_STREET_NAMES)
    cx, cy = _ROUNDABOUT_CENTER
    r = _ROUNDABOUT_RADIUS
    lo, hi = _GRID[0], _GRID[-1]

    def street_tags(highway: str) -> dict[str, str]:
        """A street's tags with one of the three width sources, chosen by the seed."""
        tags = {"highway": highway, "name": next(names)}
        source = rng.integers(3)
        if highway == "secondary":
            tags["lanes"] = str(int(rng.choice([2, 4])))
            if source == 0:
                tags["width"] = f"{rng.uniform(9.0, 13.0):.1f}"
        elif source == 0:
            tags["width"] = f"{rng.uniform(5.0, 8.0):.1f}"
        elif source == 1:
            tags["lanes"] = "2"
        return tags

    # North-south streets x = const; x = 50 is split by the roundabout, x = -50 is the secondary main road.
    classes = {-150.0: "residential", -50.0: "secondary", 50.0: "tertiary", 150.0: "residential"}
    for x in _GRID:
        tags = street_tags(classes[x])
        if x == cx:
            b.way(_densify([(x, lo), (x, cy - r)]), tags)
            b.way(_densify([(x, cy + r), (x, hi)]), dict(tags))
        else:
            b.way(_densify([(x, y) for y in _GRID]), tags)
    # East-west streets y = const; y = 50 is split by the roundabout; one residential street is one-way.
    one_way = float(rng.choice([-150.0, 150.0]))
    classes = {-150.0: "residential", -50.0: "residential", 50.0: "tertiary", 150.0: "residential"}
    for y in _GRID:
        tags = street_tags(classes[y])
        if y == one_way:
            tags.update(oneway="yes", lanes="1", width=f"{rng.uniform(3.5, 4.5):.1f}")
        if y == cy:
            b.way(_densify([(lo, y), (cx - r, y)]), tags)
            b.way(_densify([(cx + r, y), (hi, y)]), dict(tags))
        else:
            b.way(_densify([(x, y) for x in _GRID]), tags)


def _other_roads(b: _Builder, rng: np.random.Generator) -> None:
    """What a real town has beside a grid: a roundabout, a curve, a dead end, a service alley, and a footway."""
    cx, cy = _ROUNDABOUT_CENTER
    r = _ROUNDABOUT_RADIUS
    lo, hi = _GRID[0], _GRID[-1]
    # The roundabout: a closed counter-clockwise ring through the four arm junctions.
    # 28 vertices: a multiple of four, so the arms' junction nodes (at 0, 90, 180, 270 degrees) are on it.
    ring = [(cx + r * math.cos(a), cy + r * math.sin(a)) for a in np.arange(28) * (2.0 * math.pi / 28)]
    ring.append(ring[0])
    b.way(
        ring,
        {
            "highway": "tertiary",
            "junction": "roundabout",
            "width": f"{rng.uniform(6.5, 8.0):.1f}",
            "name": "Platz der Synthese",
        },
    )
    # A curved road: a quarter circle leaving the grid's south-east corner and joining the east street.
    b.way(
        _arc(hi, lo + 100.0, 100.0, -math.pi / 2, 0.0, step_m=6.0),
        {"highway": "residential", "name": "Bogenweg", "width": f"{rng.uniform(5.5, 7.0):.1f}"},
    )
    b.way(
        [(hi + 100.0, lo + 100.0), (hi + 100.0, 50.0), (hi, 50.0)],
        {"highway": "residential", "name": "Ostring", "lanes": "2"},
    )
    # A side street: a T-junction off the x = -150 street, ending blind in the block.
    b.way(
        _densify([(-150.0, 0.0), (-95.0, 0.0)]),
        {"highway": "residential", "name": "Sackgasse", "width": f"{rng.uniform(4.5, 5.5):.1f}"},
    )
    # A service alley through the south-east block, without width or lanes (class default).
    b.way(_densify([(50.0, -100.0), (150.0, -100.0)]), {"highway": "service", "service": "alley"})
    # A footway across the north-west block: a path, not road; it must not appear in the road area.
    b.way(_densify([(-140.0, 100.0), (-60.0, 100.0)]), {"highway": "footway", "surface": "paving_stones"})


def town_osm(seed: int = 0, lat: float = TOWN_LAT, lon: float = TOWN_LON) -> str:
    """The town as OSM XML (API 0.6) text, centred on (lat, lon)."""
    coords, ways = town_layout(seed)
    frame = LocalFrame(lat, lon)
    xy = np.array(coords)
    lats, lons = frame.to_geodetic(xy[:, 0], xy[:, 1])
    lines = [
        "<?xml version='1.0' encoding='UTF-8'?>",
        '<osm version="0.6" generator="mapval synth">',
        f'  <bounds minlat="{lats.min():.7f}" minlon="{lons.min():.7f}" '
        f'maxlat="{lats.max():.7f}" maxlon="{lons.max():.7f}"/>',
    ]
    for i, (la, lo) in enumerate(zip(lats, lons, strict=True), start=1):
        lines.append(f'  <node id="{i}" version="1" lat="{la:.7f}" lon="{lo:.7f}"/>')
    for w, (refs, tags) in enumerate(ways, start=1):
        lines.append(f'  <way id="{w}" version="1">')
        lines.extend(f'    <nd ref="{ref}"/>' for ref in refs)
        lines.extend(f"    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in tags.items())
        lines.append("  </way>")
    lines.append("</osm>")
    return "\n".join(lines) + "\n"


def write_town(path: str | Path, seed: int = 0, lat: float = TOWN_LAT, lon: float = TOWN_LON) -> Path:
    """Write the town's OSM XML to ``path`` (parents created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(town_osm(seed, lat, lon), encoding="utf-8")
    return path
