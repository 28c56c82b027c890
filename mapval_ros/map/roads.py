"""``RoadArrays``: the roads of a map as flat numpy arrays in lon/lat, and the tile builder.

A map is parsed once into these arrays (or read back from the road index in the
same form); a tile is cut from them by one vectorised pass: project the candidate
vertices into the tile's :class:`~mapval_ros.geo.LocalFrame`, keep the roads whose
area comes within the radius, buffer all centrelines in one shapely call. Both
sources (file and index) hand this builder identical arrays, so their tiles are
identical.

Road area geometry: each road piece is its centreline buffered by width/2 with
round joins and flat caps, so a dead end or an extract border stops at its last
node. Where an end node is shared with another road piece (a junction, a way
split) the centreline is first extended by width/2 beyond it: the polygon then
contains the whole disc of radius width/2 around the node, as a round cap would,
and junctions leave no gap. A closed way (a roundabout) is buffered as a ring.
A piece that brings its own surface (an HD map's lane, the polygon between its
bounds) keeps that polygon instead; its centreline still gives the segments.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from ..geo import LocalFrame
from .tile import MapTile, RoadSegments

JOIN_START = 1
JOIN_END = 2
_QUAD_SEGS = 4


@dataclass(frozen=True)
class RoadArrays:
    """Road pieces (centrelines) and road-area polygons, in lon/lat degrees.

    A piece is a run of a way's nodes with known locations: a way that crosses an
    extract border is cut at the missing nodes into several pieces with the same
    ``way_id``. Piece ``i`` has vertices ``lonlat[offsets[i]:offsets[i+1]]``,
    class ``classes[highway[i]]``, carriageway ``width[i]`` (m), its
    :class:`~mapval_ros.map.width.WidthSource` and ``joins[i]`` (JOIN_START /
    JOIN_END bits: end node shared with another piece). Areas are
    ``area:highway`` (or ``highway`` + ``area=yes``) polygons as WKB in lon/lat,
    ``area_id`` the way id, or minus the relation id for multipolygons.
    ``surface_wkb[i]`` is piece ``i``'s own road surface (WKB polygon in lon/lat,
    a Lanelet2 lanelet's), or None where the surface is the buffered centreline.
    ``name``/``area_name`` are what people call a piece or area (:func:`road_name`),
    so an error can be reported on the street it is on.
    """

    classes: tuple[str, ...]
    way_id: np.ndarray
    highway: np.ndarray
    width: np.ndarray
    width_source: np.ndarray
    joins: np.ndarray
    offsets: np.ndarray
    lonlat: np.ndarray
    area_id: np.ndarray
    area_highway: np.ndarray
    area_wkb: np.ndarray
    surface_wkb: np.ndarray
    name: np.ndarray
    area_name: np.ndarray

    def __len__(self) -> int:
        return len(self.way_id)

    @property
    def n_areas(self) -> int:
        return len(self.area_id)

    @property
    def lengths(self) -> np.ndarray:
        """Vertices per piece."""
        return np.diff(self.offsets)

    def piece_bbox(self) -> np.ndarray:
        """(n, 4) min_lon, min_lat, max_lon, max_lat of every piece (of its own surface too, where it has one)."""
        if len(self) == 0:
            return np.zeros((0, 4))
        starts = self.offsets[:-1]
        lo = np.minimum.reduceat(self.lonlat, starts, axis=0)
        hi = np.maximum.reduceat(self.lonlat, starts, axis=0)
        box = np.column_stack([lo, hi])
        own = self.has_surface
        if own.any():
            surface = shapely.bounds(shapely.from_wkb(self.surface_wkb[own]))
            box[own] = np.column_stack(
                [np.minimum(box[own, :2], surface[:, :2]), np.maximum(box[own, 2:], surface[:, 2:])]
            )
        return box

    @property
    def has_surface(self) -> NDArray[np.bool_]:
        """Which pieces bring their own surface polygon."""
        # elementwise "is not None" over the object array; numpy's stubs take no None operand
        has: NDArray[np.bool_] = np.not_equal(self.surface_wkb, None)  # type: ignore[call-overload]
        return has

    def area_bbox(self) -> NDArray[np.float64]:
        """(k, 4) bounding boxes of the area polygons."""
        if self.n_areas == 0:
            return np.zeros((0, 4))
        bounds: NDArray[np.float64] = shapely.bounds(shapely.from_wkb(self.area_wkb))
        return bounds

    def subset(self, pieces: np.ndarray, areas: np.ndarray) -> RoadArrays:
        """The given pieces and areas (index arrays, kept in the given order)."""
        pieces = np.asarray(pieces, dtype=np.int64)
        areas = np.asarray(areas, dtype=np.int64)
        vertex, offsets = _vertex_index(self.offsets, pieces)
        return RoadArrays(
            classes=self.classes,
            way_id=self.way_id[pieces],
            highway=self.highway[pieces],
            width=self.width[pieces],
            width_source=self.width_source[pieces],
            joins=self.joins[pieces],
            offsets=offsets,
            lonlat=self.lonlat[vertex],
            area_id=self.area_id[areas],
            area_highway=self.area_highway[areas],
            area_wkb=self.area_wkb[areas],
            surface_wkb=self.surface_wkb[pieces],
            name=self.name[pieces],
            area_name=self.area_name[areas],
        )

    @property
    def max_width(self) -> float:
        return float(self.width.max()) if len(self) else 0.0


def road_name(name: str | None, ref: str | None) -> str:
    """A road's name for people: its ``name`` tag, else its ``ref`` (a motorway's "A 5"), else ""."""
    return name or ref or ""


def names_array(names: list[str]) -> np.ndarray:
    """Names as the object array ``RoadArrays`` keeps them in (one Python str per entry)."""
    out = np.empty(len(names), dtype=object)
    out[:] = names
    return out


def _vertex_index(offsets: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertex indices of the given pieces, concatenated, and the offsets of the pieces into them."""
    lengths = offsets[1:][pieces] - offsets[:-1][pieces]
    new_offsets = np.zeros(len(pieces) + 1, dtype=np.int64)
    np.cumsum(lengths, out=new_offsets[1:])
    vertex = np.repeat(offsets[:-1][pieces] - new_offsets[:-1], lengths) + np.arange(new_offsets[-1])
    return vertex, new_offsets


def _segment_distance_to_origin(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    v = b - a
    length2 = np.einsum("ij,ij->i", v, v)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(-np.einsum("ij,ij->i", a, v) / length2, 0.0, 1.0)
    t[length2 == 0] = 0.0
    nearest = a + t[:, None] * v
    distance: NDArray[np.float64] = np.hypot(nearest[:, 0], nearest[:, 1])
    return distance


def _extend_ends(
    xy: NDArray[np.float64], offsets: NDArray[np.int64], joins: NDArray[np.uint8], width: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A copy of the vertices with the joined ends pushed width/2 outward along their end segment."""
    out: NDArray[np.float64] = xy.copy()
    for flag, end, inner in (
        (JOIN_START, offsets[:-1], offsets[:-1] + 1),
        (JOIN_END, offsets[1:] - 1, offsets[1:] - 2),
    ):
        sel = (joins & flag) != 0
        if not sel.any():
            continue
        e, i = end[sel], inner[sel]
        v = xy[e] - xy[i]
        norm = np.hypot(v[:, 0], v[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(norm[:, None] > 0, v / norm[:, None], 0.0)
        out[e] += unit * (0.5 * width[sel])[:, None]
    return out


def build_tile(roads: RoadArrays, lat: float, lon: float, radius_m: float) -> MapTile:
    """The tile of radius ``radius_m`` around (lat, lon) from candidate roads (any superset of the answer).

    A piece is in the tile when its road area (centreline ± width/2, or its own
    surface) comes within ``radius_m`` of the centre; an area polygon when it does.
    Pieces keep their whole geometry (not clipped), in the order of ``roads``,
    followed by the areas.
    """
    frame = LocalFrame(lat, lon)
    n = len(roads)
    keep = np.zeros(0, dtype=np.int64)
    road_polygons = np.zeros(0, dtype=object)
    segments = RoadSegments.empty()
    if n:
        x, y = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
        xy = np.column_stack([x, y])
        seg_mask = np.ones(len(xy) - 1, dtype=bool)
        seg_mask[roads.offsets[1:-1] - 1] = False
        seg_start = np.flatnonzero(seg_mask)
        dist = _segment_distance_to_origin(xy[seg_start], xy[seg_start + 1])
        nearest = np.minimum.reduceat(dist, roads.offsets[:-1] - np.arange(n))
        reach = nearest <= radius_m + 0.5 * roads.width
        own = roads.has_surface
        surfaces = np.empty(n, dtype=object)
        if own.any():
            surfaces[own] = shapely.transform(shapely.from_wkb(roads.surface_wkb[own]), _to_local(frame))
            reach[own] = shapely.distance(surfaces[own], shapely.Point(0.0, 0.0)) <= radius_m
        keep = np.flatnonzero(reach)
    if len(keep):
        vertex, offsets = _vertex_index(roads.offsets, keep)
        kxy = xy[vertex]
        width = roads.width[keep]
        piece_of_vertex = np.repeat(np.arange(len(keep)), np.diff(offsets))
        lines = shapely.linestrings(_extend_ends(kxy, offsets, roads.joins[keep], width), indices=piece_of_vertex)
        road_polygons = surfaces[keep]
        buffered = ~own[keep]
        road_polygons[buffered] = shapely.buffer(
            lines[buffered], 0.5 * width[buffered], quad_segs=_QUAD_SEGS, cap_style="flat", join_style="round"
        )
        seg_mask = np.ones(len(kxy) - 1, dtype=bool)
        seg_mask[offsets[1:-1] - 1] = False
        s = np.flatnonzero(seg_mask)
        s = s[np.any(kxy[s] != kxy[s + 1], axis=1)]
        seg_piece = piece_of_vertex[s]
        segments = RoadSegments(kxy[s], kxy[s + 1], width[seg_piece], seg_piece.astype(np.int64))
    area_polygons, area_keep = _tile_areas(roads, frame, radius_m)
    return MapTile(
        frame,
        lat,
        lon,
        radius_m,
        polygons=np.concatenate([road_polygons, area_polygons]),
        way_ids=np.concatenate([roads.way_id[keep], roads.area_id[area_keep]]),
        highway=np.array(
            [roads.classes[c] for c in roads.highway[keep]] + [roads.classes[c] for c in roads.area_highway[area_keep]],
            dtype=object,
        ),
        segments=segments,
        names=np.concatenate([roads.name[keep], roads.area_name[area_keep]]),
    )


def _to_local(frame: LocalFrame) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """A shapely.transform function: (n, 2) lon/lat to the frame's local metres."""

    def project(lonlat: NDArray[np.float64]) -> NDArray[np.float64]:
        x, y = frame.to_local(lonlat[:, 1], lonlat[:, 0])
        local: NDArray[np.float64] = np.column_stack([x, y])
        return local

    return project


def _tile_areas(roads: RoadArrays, frame: LocalFrame, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    if roads.n_areas == 0:
        return np.zeros(0, dtype=object), np.zeros(0, dtype=np.int64)
    geoms = shapely.transform(shapely.from_wkb(roads.area_wkb), _to_local(frame))
    keep = np.flatnonzero(shapely.distance(geoms, shapely.Point(0.0, 0.0)) <= radius_m)
    return geoms[keep], keep
