"""The fit as edits of the OSM file: nodes moved across their ways, ``width`` and ``mapval:*`` tags, added ways.

A way's offset moves each of its nodes along the way's normal there (the mean
of the normals of the segments meeting at the node: a curve stays a curve). A
node shared by several road ways must satisfy each of them: it goes to the
least-squares point of their moved lines (two crossing ways: their new
crossing), where a way left as mapped holds its line, so a junction stays a
junction and an unchanged road is not dragged along.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import osmium
from numpy.typing import NDArray

from ..geo import LocalFrame
from ..map.osm_writer import MapEdits, NewWay, new_way_id
from .repair_added import AddedRoad
from .repair_fit import Ways
from .repair_solve import WayFit

#: Changes below these are within a BEV cell (0.2 m) of the map: the way is left as it is.
MIN_OFFSET_M = 0.1
MIN_WIDTH_CHANGE_M = 0.2
#: Widths are written to a decimetre, and inside what the map reader accepts (``config/roads.yaml``).
WIDTH_LIMITS_M = (2.0, 50.0)
TAG_PREFIX = "mapval:"


@dataclass(frozen=True)
class WayChange:
    """One changed or added way, as ``map_changes.csv`` lists it (``way_id`` negative for an added way)."""

    way_id: int
    name: str
    highway: str
    change: str
    width_before_m: float
    width_after_m: float
    offset_m: float
    offset_sigma_m: float
    frames: int
    residual_m: float
    lonlat: NDArray[np.float64]


def changed_ways(ways: Ways, fit: WayFit) -> NDArray[np.int64]:
    """Indices of the fitted ways whose offset or width differs enough from the map."""
    big = (np.abs(fit.applied_offset) >= MIN_OFFSET_M) | (np.abs(fit.width - ways.width) >= MIN_WIDTH_CHANGE_M)
    return np.flatnonzero(fit.fitted & big)


@dataclass(frozen=True)
class WayNodes:
    """The mapped ways' node ids, those nodes' locations (lon, lat), and which ways have a ``width:carriageway`` tag
    (the reader prefers it to ``width``): read from the map file once a study, since every fit (the whole drive's
    and each fold's) edits the same ways, and a country's file takes long to read."""

    refs: dict[int, list[int]]
    where: dict[int, tuple[float, float]]
    carriageway: set[int]

    @classmethod
    def read(cls, path: Path, way_ids: set[int]) -> WayNodes:
        refs: dict[int, list[int]] = {}
        carriageway: set[int] = set()
        for way in osmium.FileProcessor(str(path), osmium.osm.WAY):
            if isinstance(way, osmium.osm.Way) and way.id in way_ids:
                refs[way.id] = [n.ref for n in way.nodes]
                if "width:carriageway" in way.tags:
                    carriageway.add(way.id)
        wanted = {r for rs in refs.values() for r in rs}
        where: dict[int, tuple[float, float]] = {}
        for node in osmium.FileProcessor(str(path), osmium.osm.NODE):
            if isinstance(node, osmium.osm.Node) and node.id in wanted and node.location.valid():
                where[node.id] = (node.location.lon, node.location.lat)
        return cls(refs, where, carriageway)


def _node_moves(
    frame: LocalFrame,
    refs: dict[int, list[int]],
    where: dict[int, tuple[float, float]],
    offset_of: dict[int, float],
) -> dict[int, tuple[float, float]]:
    """The moved nodes' new (lon, lat): each node to the least-squares point of its ways' moved lines."""
    node_ids = np.array(sorted(where), dtype=np.int64)
    lonlat = np.array([where[i] for i in node_ids], dtype=np.float64).reshape(-1, 2)
    x, y = frame.to_local(lonlat[:, 1], lonlat[:, 0])
    xy = np.column_stack([x, y])
    # Per node the normal equations of its ways' lines: Σ n nᵀ · move = Σ n · offset.
    normal_eq = np.zeros((len(node_ids), 2, 2))
    rhs = np.zeros((len(node_ids), 2))
    touched = np.zeros(len(node_ids), dtype=bool)
    for way_id, nodes in refs.items():
        index = np.searchsorted(node_ids, [n for n in nodes if n in where])
        if len(index) < 2:
            continue
        step = np.diff(xy[index], axis=0)
        norm = np.hypot(step[:, 0], step[:, 1])
        left = np.where(
            norm[:, None] > 0, np.column_stack([-step[:, 1], step[:, 0]]) / np.maximum(norm, 1e-9)[:, None], 0.0
        )
        n = np.zeros((len(index), 2))
        n[1:] += left
        n[:-1] += left
        n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-9)[:, None]
        np.add.at(normal_eq, index, n[:, :, None] * n[:, None, :])
        if way_id in offset_of:
            np.add.at(rhs, index, n * offset_of[way_id])
            touched[index] = True
    moved = np.flatnonzero(touched)
    if len(moved) == 0:
        return {}
    move = np.linalg.solve(normal_eq[moved] + 1e-6 * np.eye(2), rhs[moved][:, :, None])[:, :, 0]
    kept = np.hypot(move[:, 0], move[:, 1]) >= 1e-3  # a node held by its other ways stays as it was
    moved, move = moved[kept], move[kept]
    lat, lon = frame.to_geodetic(xy[moved, 0] + move[:, 0], xy[moved, 1] + move[:, 1])
    return {int(i): (float(a), float(b)) for i, a, b in zip(node_ids[moved], lon, lat, strict=True)}


def _changed(
    w: int, ways: Ways, fit: WayFit, carriageway: bool, vertices: NDArray[np.float64]
) -> tuple[dict[str, str], WayChange]:
    """A changed way's new tags and its row of ``map_changes``."""
    offset = float(fit.applied_offset[w])
    width = float(np.clip(fit.width[w], *WIDTH_LIMITS_M))
    kinds = [
        k
        for k, big in (
            ("offset", abs(offset) >= MIN_OFFSET_M),
            ("width", abs(fit.width[w] - ways.width[w]) >= MIN_WIDTH_CHANGE_M),
        )
        if big
    ]
    tags = {
        "width": f"{width:.1f}",
        f"{TAG_PREFIX}repair": ";".join(kinds),
        f"{TAG_PREFIX}width_before": f"{ways.width[w]:.1f}",
        f"{TAG_PREFIX}frames": str(int(fit.frames[w])),
    }
    if "offset" in kinds:
        tags[f"{TAG_PREFIX}offset"] = f"{offset:+.2f}"
    if carriageway:
        tags["width:carriageway"] = f"{width:.1f}"
    change = WayChange(
        int(ways.ids[w]),
        str(ways.names[w]),
        str(ways.highway[w]),
        "+".join(kinds),
        float(ways.width[w]),
        width,
        offset,
        float(fit.offset_sigma[w]),
        int(fit.frames[w]),
        float(fit.residual[w]),
        vertices,
    )
    return tags, change


def _added(frame: LocalFrame, new_id: int, road: AddedRoad) -> tuple[NewWay, WayChange]:
    """An added road as a new way (a ``highway=service``, two nodes) and its row of ``map_changes``."""
    ends = np.array([road.start, road.end])
    lat, lon = frame.to_geodetic(ends[:, 0], ends[:, 1])
    line = np.column_stack([lon, lat])
    width = round(road.width, 1)
    tags = {
        "highway": "service",
        "width": f"{width:.1f}",
        "source": "mapval",
        f"{TAG_PREFIX}repair": "added",
        f"{TAG_PREFIX}frames": str(road.frames),
    }
    nan = float("nan")
    return NewWay(tags, line), WayChange(new_id, "", "service", "added", nan, width, 0.0, nan, road.frames, nan, line)


def build_edits(
    nodes: WayNodes, frame: LocalFrame, ways: Ways, fit: WayFit, added: list[AddedRoad]
) -> tuple[MapEdits, list[WayChange]]:
    """The edits of the map file whose ``ways`` have these ``nodes``, and the rows of ``map_changes``."""
    changed = changed_ways(ways, fit)
    offset = fit.applied_offset
    offset_of = {int(ways.ids[w]): float(offset[w]) for w in changed if abs(offset[w]) >= MIN_OFFSET_M}
    refs, where, carriageway = nodes.refs, nodes.where, nodes.carriageway
    edits = MapEdits()
    edits.moved_nodes = _node_moves(frame, refs, where, offset_of)
    rows = []
    for w in changed:
        way_id = int(ways.ids[w])
        vertices = [edits.moved_nodes.get(n, where[n]) for n in refs.get(way_id, []) if n in where]
        tags, row = _changed(w, ways, fit, way_id in carriageway, np.array(vertices).reshape(-1, 2))
        edits.way_tags[way_id] = tags
        rows.append(row)
    for k, road in enumerate(added):
        new_way, row = _added(frame, new_way_id(k), road)
        edits.new_ways.append(new_way)
        rows.append(row)
    return edits, rows
