"""Whether the map has a road near the vehicle: a frame with none there is measured but not judged.

A vehicle drives on a road. When the map has no road centreline within a radius R
of the pose a frame is validated at (before any correction), either the map lacks
the road the vehicle is on (real maps do) or the pose is that far off; in both cases
the metrics measure the map, not the segmentation (a perfect one gets IoS and dice
0), so the frame is not judged: the node raises no alarm on it and a study fits no
threshold to it (docs/study.md, *Thresholds at a false-alarm rate*). The centreline
segments are the ones the localization's search area is cut from
(:meth:`~.tile.MapTile.segments_near`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # an annotation only: the commands' help texts read COVERAGE_RADIUS_M without the map's imports
    from .tile import MapTile

#: R by default, metres: the localization's default search radius. With a 5 m GPS fix the centreline of the
#: vehicle's road is within half a road width, the map's offset and the fix's error (3σ) of the fix.
COVERAGE_RADIUS_M = 15.0


def no_road_near(tile: MapTile, lat: float, lon: float, radius_m: float) -> str:
    """``""`` when the tile has a road centreline within ``radius_m`` of (lat, lon), else why the frame there is
    not judged. The tile must hold every road within ``radius_m`` of the point (ValueError otherwise: the answer
    would depend on where the tile was cut)."""
    x, y = (float(v) for v in tile.to_local(lat, lon))
    if not tile.covers_local(x, y, radius_m):
        raise ValueError(f"{tile} does not cover {radius_m:g} m around {lat:.6f}, {lon:.6f}")
    if len(tile.segments_near(x, y, radius_m)):
        return ""
    return (
        f"not judged: the map has no road within {radius_m:g} m of the vehicle "
        "(a road the map lacks, or a pose that far off)"
    )
