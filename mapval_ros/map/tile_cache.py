"""Map tiles kept between frames: a run cuts a tile once and serves the frames near it from memory.

:class:`RecentTiles` is what every holder of tiles shares: the last few, most
recently used first, the oldest dropped. :class:`TileCache` serves a run over
frames (``mapval validate``, ``mapval localize``, the study) with it, in one of two ways:

- as a drive goes (the default): any held tile that covers the pose's reach
  serves; a new one is cut centred on the pose. Fewest cuts, but which tile a
  frame gets depends on the frames before it;
- on a fixed grid (``snap_m``): the tile serving a pose is the one centred on the
  cell of a fixed grid, in the map's own frame, that holds the pose. A tile's
  local frame is centred on the tile, and a map rasterised in two frames differs
  in the last cell of a road edge now and then; where "the frame before" is
  whatever a worker did before (the study on a pool or a cluster), only this
  gives a frame the same numbers on every run.

The node's :class:`~mapval_ros.runtime.tile_holder.TileHolder` keeps its cuts in a
:class:`RecentTiles` too; it adds what a live node needs (a loader thread that
cuts ahead of the vehicle, waits with a deadline).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Generic, Protocol, TypeVar

from ..geo import GeoPose, LocalFrame
from .tile import MapTile

#: Tile radius (m): a tile serves every frame within a few hundred metres.
TILE_RADIUS_M = 300.0
#: How much further than the bird's-eye view's farthest corner a run's tile reaches (m): a road whose edge
#: lies just past the view's corner is still in the tile.
REACH_MARGIN_M = 5.0

T = TypeVar("T")


class TileCutter(Protocol):
    """What tiles are cut from (:class:`~mapval_ros.map.source.RoadSource`, or a stand-in)."""

    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile: ...


class TileSource(TileCutter, Protocol):
    """A :class:`TileCutter` that knows the box of its roads (where the grid of snapped tiles is laid)."""

    @property
    def bbox(self) -> tuple[float, float, float, float]: ...


class RecentTiles(Generic[T]):
    """At most ``capacity`` items, most recently used first; adding one more drops the least recently used."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self._items: list[T] = []

    def __iter__(self) -> Iterator[T]:
        """Most recently used first (a copy: the caller may remove while it iterates)."""
        return iter(list(self._items))

    def __contains__(self, item: object) -> bool:
        return item in self._items

    def find(self, serves: Callable[[T], bool]) -> T | None:
        """The most recently used item that ``serves``, or None."""
        return next((item for item in self._items if serves(item)), None)

    def use(self, item: T) -> None:
        """Mark a held item as the most recently used."""
        self._items.remove(item)
        self._items.insert(0, item)

    def add(self, item: T) -> None:
        self._items.insert(0, item)
        del self._items[self.capacity :]

    def remove(self, item: T) -> None:
        self._items.remove(item)


class TileCache:
    """The tiles of one map for a run over frames: :meth:`around` serves a pose from memory or cuts its tile.

    ``reach_m`` is how far around a pose its tile must hold roads; ``keep`` how
    many tiles are held; ``snap_m`` the cell of the fixed grid tiles are centred
    on (None: centred on the pose that needed a new one). A tile reaches at least
    ``radius_m``, and far enough that every pose it serves sees ``reach_m`` inside it.
    """

    def __init__(
        self,
        source: TileSource,
        reach_m: float,
        radius_m: float = TILE_RADIUS_M,
        keep: int = 1,
        snap_m: float | None = None,
    ) -> None:
        self.source = source
        self.reach_m = reach_m
        self.snap_m = snap_m
        # The poses a tile serves lie within reach_m of its centre as the drive goes (a tile of twice the
        # reach), within a cell of it on the grid.
        self.radius_m = max(radius_m, reach_m + (snap_m if snap_m is not None else reach_m))
        # Each tile with the grid cell it is centred on (None: cut as the drive goes).
        self._tiles: RecentTiles[tuple[tuple[int, int] | None, MapTile]] = RecentTiles(keep)
        self._frame: LocalFrame | None = None
        if snap_m is not None:
            min_lon, min_lat, max_lon, max_lat = source.bbox
            self._frame = LocalFrame(0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon))
        self.loads = 0

    @property
    def tile(self) -> MapTile | None:
        """The most recently used tile (None before the first)."""
        return next((tile for _, tile in self._tiles), None)

    def around(self, pose: GeoPose) -> MapTile:
        lat, lon = pose.lat, pose.lon
        cell: tuple[int, int] | None = None
        if self._frame is None or self.snap_m is None:
            held = self._tiles.find(lambda held: held[1].covers(lat, lon, self.reach_m))
        else:
            x, y = (float(v) for v in self._frame.to_local(lat, lon))
            cell = (math.floor(x / self.snap_m), math.floor(y / self.snap_m))
            held = self._tiles.find(lambda held: held[0] == cell)
            lat, lon = (float(v) for v in self._frame.to_geodetic(*((i + 0.5) * self.snap_m for i in cell)))
        if held is None:
            held = (cell, self.source.tile(lat, lon, self.radius_m))
            self.loads += 1
            self._tiles.add(held)
        else:
            self._tiles.use(held)
        return held[1]
