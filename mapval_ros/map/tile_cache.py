"""Map tiles kept between frames, on one grid: a run cuts a tile once and serves the frames near it from memory.

A tile's local frame is centred on the tile, and a map rasterised in two frames
differs in the last cell of a road edge now and then; so that a frame gets the same
numbers whichever run validates it (the node, ``mapval validate --bag`` or
``--dataset``, the study on a pool or a cluster, whatever came before it), the tile
a frame is validated on is a function of its position alone: :class:`TileGrid` lays
a fixed grid of :data:`GRID_CELL_M` cells in the map's own frame, and a frame's
tile is the one centred on the cell that holds it (what else the tile holds,
beyond the frame's reach, does not change its numbers: pieces are not clipped).

:class:`RecentTiles` is what every holder of tiles shares: the last few, most
recently used first, the oldest dropped. :class:`TileCache` serves a run over
frames (``mapval validate``, ``mapval localize``, the study) with it, on the grid,
or, for a search whose reach is no frame's view (the pose correction), as a drive
goes: any held tile that covers the pose's reach serves, and a new one is cut
centred on the pose. The node's :class:`~mapval_ros.runtime.tile_holder.TileHolder`
keeps its cuts in a :class:`RecentTiles` on the same grid; it adds what a live
node needs (a loader thread that cuts ahead of the vehicle, waits with a deadline).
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
#: The side of the grid's cells (m): a tile reaches this much further than the frames it serves need.
GRID_CELL_M = 100.0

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

    def find_or_add(self, serves: Callable[[T], bool], make: Callable[[], T]) -> T:
        """The most recently used item that ``serves``, marked used; else the one ``make`` gives, added."""
        item = self.find(serves)
        if item is None:
            item = make()
            self.add(item)
        else:
            self.use(item)
        return item

    def use(self, item: T) -> None:
        """Mark a held item as the most recently used."""
        self._items.remove(item)
        self._items.insert(0, item)

    def add(self, item: T) -> None:
        self._items.insert(0, item)
        del self._items[self.capacity :]

    def remove(self, item: T) -> None:
        self._items.remove(item)


class TileGrid:
    """The fixed grid of ``cell_m`` cells, in a frame centred on the map's box, that tiles are centred on."""

    def __init__(self, bbox: tuple[float, float, float, float], cell_m: float = GRID_CELL_M) -> None:
        min_lon, min_lat, max_lon, max_lat = bbox
        self.frame = LocalFrame(0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon))
        self.cell_m = cell_m

    def cell(self, lat: float, lon: float) -> tuple[int, int]:
        """The cell that holds (lat, lon)."""
        return self.local_cell(*self.frame.point_to_local(lat, lon))

    def local_cell(self, x: float, y: float) -> tuple[int, int]:
        """The cell that holds (x, y) of the grid's frame (m)."""
        return math.floor(x / self.cell_m), math.floor(y / self.cell_m)

    def centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        """(lat, lon) of the cell's centre: where its tile is cut."""
        lat, lon = self.frame.to_geodetic(*((i + 0.5) * self.cell_m for i in cell))
        return float(lat), float(lon)

    def radius_m(self, reach_m: float) -> float:
        """The radius of a cell's tile for frames that need ``reach_m`` around them: every point of the cell is
        within half its diagonal of the centre (a cell, to spare)."""
        return reach_m + self.cell_m


class TileCache:
    """The tiles of one map for a run over frames: :meth:`around` serves a pose from memory or cuts its tile.

    ``reach_m`` is how far around a pose its tile must hold roads; ``keep`` how
    many tiles are held; ``on_grid`` whether tiles are the grid's (else centred on
    the pose that needed a new one, of twice the reach). A tile reaches at least
    ``radius_m``, and far enough that every pose it serves sees ``reach_m`` inside it.
    """

    def __init__(
        self,
        source: TileSource,
        reach_m: float,
        radius_m: float = TILE_RADIUS_M,
        keep: int = 1,
        on_grid: bool = True,
    ) -> None:
        self.source = source
        self.reach_m = reach_m
        self.grid = TileGrid(source.bbox) if on_grid else None
        self.radius_m = max(radius_m, self.grid.radius_m(reach_m) if self.grid is not None else 2 * reach_m)
        # Each tile with the grid cell it is centred on (None: cut as the drive goes).
        self._tiles: RecentTiles[tuple[tuple[int, int] | None, MapTile]] = RecentTiles(keep)
        self.loads = 0

    @property
    def tile(self) -> MapTile | None:
        """The most recently used tile (None before the first)."""
        return next((tile for _, tile in self._tiles), None)

    def around(self, pose: GeoPose) -> MapTile:
        lat, lon = pose.lat, pose.lon
        cell: tuple[int, int] | None = None
        if self.grid is None:
            held = self._tiles.find(lambda held: held[1].covers(lat, lon, self.reach_m))
        else:
            cell = self.grid.cell(lat, lon)
            held = self._tiles.find(lambda held: held[0] == cell)
            lat, lon = self.grid.centre(cell)
        if held is None:
            held = (cell, self.source.tile(lat, lon, self.radius_m))
            self.loads += 1
            self._tiles.add(held)
        else:
            self._tiles.use(held)
        return held[1]
