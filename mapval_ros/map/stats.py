"""``MapStats``: what a map holds and what was left out, for ``mapval map info`` and the index."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import shapely
from pyproj import Geod

from .osm_reader import ReadCounts
from .roads import RoadArrays

_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class MapStats:
    """Counts and sizes of a road map.

    ``length_km`` is the geodesic length of all road centrelines; ``area_km2`` is
    width × length summed over pieces plus the ``area:highway`` polygons' geodesic
    area, so overlaps at junctions count twice (a few per cent high in a city);
    it is cheap on a country extract, where the exact union is not. Pieces with
    their own surface (Lanelet2 lanelets, which overlap wherever lanes cross) add
    the geodesic area of their union instead: an HD map is city-sized.
    ``road_lanelets`` > 0 marks a map read from Lanelet2 (``ways_per_class`` then
    counts lanelets per subtype).
    """

    source: str
    format: str
    road_ways: int
    road_pieces: int
    road_areas: int
    length_km: float
    area_km2: float
    bbox: tuple[float, float, float, float]
    ways_with_width_tag: int
    width_tags_rejected: int
    ways_with_lane_widths: int
    ways_with_lanes: int
    ways_cut_at_missing_nodes: int
    ways_per_class: dict[str, int]
    areas_per_class: dict[str, int]
    skipped: dict[str, int]
    # Added after the first index schema: an older index lacks them and reads them as 0.
    lanes_tags_rejected: int = 0
    coordinates_rejected: int = 0
    read_through_sorted_copy: bool = False
    duplicate_ids: int = 0
    deleted_objects_left_out: int = 0
    new_objects_renumbered: int = 0
    road_lanelets: int = 0
    lanelet_reader_errors: int = 0
    lanelet_polygons_repaired: int = 0

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["bbox"] = list(self.bbox)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MapStats:
        values = dict(data)
        values["bbox"] = tuple(float(v) for v in values["bbox"])
        return cls(**values)

    def lines(self) -> list[str]:
        """A human-readable summary, one fact per line."""
        if self.road_lanelets:
            return self._lanelet_lines()
        b = self.bbox
        out = [
            f"source          {self.source} ({self.format})",
            f"road ways       {self.road_ways} ({self.road_pieces} pieces), {self.road_areas} road-area polygons",
            f"length          {self.length_km:.3f} km",
            f"area            {self.area_km2:.4f} km2 (width x length; junction overlaps counted twice)",
            f"bbox (lon/lat)  {b[0]:.6f} {b[1]:.6f} {b[2]:.6f} {b[3]:.6f}",
            f"width from      width tag {self.ways_with_width_tag} (rejected tags {self.width_tags_rejected}), "
            f"width:lanes {self.ways_with_lane_widths}, lanes {self.ways_with_lanes} (rejected lanes tags "
            f"{self.lanes_tags_rejected}), class default the rest",
            f"cut at missing nodes  {self.ways_cut_at_missing_nodes} ways; "
            f"road nodes with impossible coordinates {self.coordinates_rejected} (left out)",
            "ways per class  "
            + ", ".join(f"{k} {v}" for k, v in sorted(self.ways_per_class.items(), key=lambda kv: -kv[1])),
        ]
        if self.areas_per_class:
            out.append("areas per class " + ", ".join(f"{k} {v}" for k, v in sorted(self.areas_per_class.items())))
        out.append("left out        " + (", ".join(f"{k} {v}" for k, v in sorted(self.skipped.items())) or "nothing"))
        if self.read_through_sorted_copy:
            out.append(
                f"read sorted     the file is not in id order or has editor ids: read through a sorted copy; "
                f"{self.deleted_objects_left_out} deleted objects left out, {self.duplicate_ids} repeated ids "
                f"(first kept), {self.new_objects_renumbered} new (negative) ids renumbered"
            )
        return out

    def _lanelet_lines(self) -> list[str]:
        b = self.bbox
        return [
            f"source          {self.source} ({self.format})",
            f"road lanelets   {self.road_lanelets} ("
            + ", ".join(f"{k} {v}" for k, v in sorted(self.ways_per_class.items(), key=lambda kv: -kv[1]))
            + ")",
            f"length          {self.length_km:.3f} km of lanelet centrelines",
            f"area            {self.area_km2:.4f} km2 (union of the road lanelets)",
            f"bbox (lon/lat)  {b[0]:.6f} {b[1]:.6f} {b[2]:.6f} {b[3]:.6f}",
            "left out        " + (", ".join(f"{k} {v}" for k, v in sorted(self.skipped.items())) or "nothing"),
            f"reader          {self.lanelet_reader_errors} problems reported by Lanelet2; "
            f"{self.lanelet_polygons_repaired} self-intersecting lanelet polygons made valid",
        ]


def compute_stats(roads: RoadArrays, counts: ReadCounts, source: str, fmt: str) -> MapStats:
    rewritten = counts.rewritten
    lonlat = roads.lonlat
    length_km = 0.0
    area_m2 = 0.0
    boxes = []
    if len(roads):
        seg_mask = np.ones(len(lonlat) - 1, dtype=bool)
        seg_mask[roads.offsets[1:-1] - 1] = False
        s = np.flatnonzero(seg_mask)
        _, _, dist = _GEOD.inv(lonlat[s, 0], lonlat[s, 1], lonlat[s + 1, 0], lonlat[s + 1, 1])
        piece = np.searchsorted(roads.offsets, s, side="right") - 1
        own = roads.has_surface
        length_km = float(np.sum(dist)) / 1000.0
        area_m2 = float(np.sum(np.where(own[piece], 0.0, dist * roads.width[piece])))
        if own.any():
            area_m2 += abs(
                _GEOD.geometry_area_perimeter(shapely.union_all(shapely.from_wkb(roads.surface_wkb[own])))[0]
            )
        box = roads.piece_bbox()
        boxes.append(np.concatenate([box[:, :2].min(axis=0), box[:, 2:].max(axis=0)]))
    if roads.n_areas:
        geoms = shapely.from_wkb(roads.area_wkb)
        area_m2 += sum(abs(_GEOD.geometry_area_perimeter(g)[0]) for g in geoms)
        bounds = shapely.bounds(geoms)
        boxes.append(np.concatenate([bounds[:, :2].min(axis=0), bounds[:, 2:].max(axis=0)]))
    box = np.vstack(boxes)
    bbox = (float(box[:, 0].min()), float(box[:, 1].min()), float(box[:, 2].max()), float(box[:, 3].max()))
    return MapStats(
        source=source,
        format=fmt,
        road_ways=counts.road_ways,
        road_pieces=len(roads),
        road_areas=roads.n_areas,
        length_km=round(length_km, 6),
        area_km2=round(area_m2 / 1e6, 8),
        bbox=bbox,
        ways_with_width_tag=counts.width_tag,
        width_tags_rejected=counts.width_tag_rejected,
        ways_with_lane_widths=counts.lane_widths,
        ways_with_lanes=counts.lanes,
        ways_cut_at_missing_nodes=counts.ways_cut,
        ways_per_class=dict(counts.ways_per_class),
        areas_per_class=dict(counts.areas_per_class),
        skipped=dict(counts.skipped),
        lanes_tags_rejected=counts.lanes_tag_rejected,
        coordinates_rejected=counts.coordinates_rejected,
        read_through_sorted_copy=rewritten is not None,
        duplicate_ids=rewritten.duplicates if rewritten else 0,
        deleted_objects_left_out=rewritten.deleted if rewritten else 0,
        new_objects_renumbered=rewritten.new_objects if rewritten else 0,
        road_lanelets=counts.road_lanelets,
        lanelet_reader_errors=counts.reader_errors,
        lanelet_polygons_repaired=counts.polygons_repaired,
    )
