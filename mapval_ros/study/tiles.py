"""The study's tiles: on the fixed grid, so a frame's numbers do not depend on the frames a worker did before it.

On a pool or a cluster "the previous frame" is whatever the worker did before, so
tiles reused as a drive goes would give other numbers on every run; the study's
tiles are the grid's (:class:`~mapval_ros.map.tile_cache.TileCache` says why that matters).
"""

from __future__ import annotations

from ..map.tile_cache import TileCache, TileSource

#: Tiles held per map (a Cityscapes sequence stays within a few cells).
KEEP = 6


def snapped_tiles(source: TileSource, reach_m: float) -> TileCache:
    """The tiles of one map for the study: ``reach_m`` around each pose, centred on the grid, and no larger than
    that needs (the reach and a cell: :meth:`~mapval_ros.map.tile_cache.TileGrid.radius_m`). A study's frames lie
    one a Cityscapes snippet, tens to hundreds of metres apart, so most cut a tile of their own: the 300 m of
    a tile that serves a drive (``TILE_RADIUS_M``) would hold three times the roads for none of them to use."""
    return TileCache(source, reach_m, radius_m=reach_m, keep=KEEP)
