"""Map tiles whose centre depends on the pose alone, so a frame's numbers do not depend on the frames before it.

A tile's local metric frame is centred on the tile, and a map rasterised in two
frames differs in the last cell of a road edge now and then. ``mapval validate``
reuses the tile of the previous frame while it covers the next; on a pool or a
cluster "the previous frame" is whatever the worker did before, so the study
would give other numbers on every run. Here the tile serving a pose is the one
centred on the cell of a fixed :data:`SNAP_M` grid (in the map's own frame) that
holds the pose; the last few are kept.
"""

from __future__ import annotations

import math
from collections import OrderedDict

from ..geo import GeoPose, LocalFrame
from ..map.source import RoadSource
from ..map.tile import MapTile

SNAP_M = 100.0
#: Tiles held per map (a Cityscapes sequence stays within a few cells).
KEEP = 6
MIN_RADIUS_M = 300.0


class SnappedTiles:
    """``around(pose)`` as :class:`~mapval_ros.dataset.caches.TileCache` has it, from tiles on a fixed grid."""

    def __init__(self, source: RoadSource, reach_m: float) -> None:
        self.source = source
        self.reach_m = reach_m
        self.radius_m = max(MIN_RADIUS_M, reach_m + SNAP_M)
        min_lon, min_lat, max_lon, max_lat = source.bbox
        self.frame = LocalFrame(0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon))
        self._tiles: OrderedDict[tuple[int, int], MapTile] = OrderedDict()
        self.loads = 0

    def around(self, pose: GeoPose) -> MapTile:
        x, y = (float(v) for v in self.frame.to_local(pose.lat, pose.lon))
        key = (math.floor(x / SNAP_M), math.floor(y / SNAP_M))
        tile = self._tiles.get(key)
        if tile is None:
            lat, lon = (float(v) for v in self.frame.to_geodetic((key[0] + 0.5) * SNAP_M, (key[1] + 0.5) * SNAP_M))
            tile = self._tiles[key] = self.source.tile(lat, lon, self.radius_m)
            self.loads += 1
            while len(self._tiles) > KEEP:
                self._tiles.popitem(last=False)
        else:
            self._tiles.move_to_end(key)
        return tile
