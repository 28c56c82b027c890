"""Small hand-written OpenStreetMap files for the tests: real OSM XML, opened by the project's own reader."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

from mapval_ros.geo import LocalFrame


def write_osm(path: Path, nodes: dict[int, tuple[float, float]], ways: list[tuple[int, list[int], dict]],
              relations: list[tuple[int, list[tuple[int, str]], dict]] = ()) -> Path:
    """An OSM XML file: nodes {id: (lat, lon)}, ways [(id, node ids, tags)], relations [(id, [(way id, role)], tags)]."""
    def tags(t: dict) -> str:
        return "".join(f"<tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in t.items())
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    lines += [f'<node id="{i}" version="1" lat="{lat!r}" lon="{lon!r}"/>' for i, (lat, lon) in nodes.items()]
    lines += [f'<way id="{i}" version="1">' + "".join(f'<nd ref="{n}"/>' for n in nds) + tags(t) + "</way>"
              for i, nds, t in ways]
    lines += [f'<relation id="{i}" version="1">' + "".join(f'<member type="way" ref="{w}" role="{r}"/>' for w, r in members)
              + tags(t) + "</relation>" for i, members, t in relations]
    lines.append("</osm>")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


#: Points of a crossroads, metres (east, north): a north-south street 1-2-3 and an east-west one 4-2-5.
CROSSROADS = ((0.0, -300.0), (0.0, 0.0), (0.0, 300.0), (-300.0, 0.0), (300.0, 0.0))


def local_roads(path: Path, lat: float, lon: float, points: Sequence[tuple[float, float]],
                ways: Sequence[Sequence[int]], width: float | str, highway: str = "residential") -> Path:
    """Ways of ``width`` m through ``points`` given in metres (east, north) of (lat, lon); node ids count from 1."""
    east, north = np.array(points, dtype=float).T
    lats, lons = LocalFrame(lat, lon).to_geodetic(east, north)
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lats, lons))}
    tags = {"highway": highway, "width": str(width)}
    return write_osm(path, nodes, [(k + 1, list(nds), tags) for k, nds in enumerate(ways)])
