"""The map tiles around the vehicle, held in memory, cut ahead of need (no ROS).

Every frame is validated on the tile of the grid cell that holds its pose
(:class:`~mapval_ros.map.tile_cache.TileGrid`, the grid ``mapval validate`` and the
study cut on: so a frame gets the same numbers online, from a bag or from a dataset,
whatever the node did before), or says why the map has none. :meth:`TileHolder.tile_for`
answers at once when that tile is in memory; when not, it is cut on the spot (its
time: docs/benchmarks.md, *Map*), or, when the loader thread is already cutting it,
waited for, at most ``wait_s``. Skipping a frame to spare it that wait would buy nothing.

The loader thread opens the map file once and cuts tiles ahead of need, around
each fix (:meth:`TileHolder.prefetch`, called as fixes arrive, usually before their
frame does): the tile of the fix's cell, and, when the fix before was within
``prefetch_m`` (a drive, not a replay jumping), those of the cells the vehicle reaches
within ``prefetch_m`` if it goes on as it came, so a drive finds its next cell's tile
in memory. A cell's tile holds the roads within ``reach_m`` (the bird's-eye view's, and
the self-correction's search) of anywhere in the cell.

The last ``capacity`` tiles are kept: frames still queued for an earlier place
keep theirs. A tile without any road means the map has no coverage there when the
``tile_radius_m`` tile cut around the cell's centre to tell has none either (a
place with roads within ``tile_radius_m`` but none in view is validated on that tile,
which has the cell's centre too); a cut that fails is retried after ``retry_s``
seconds, not on every frame.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path

from ..errors import MapError, MapvalError
from ..map import open_map
from ..map.tile import MapTile
from ..map.tile_cache import RecentTiles, TileGrid, TileSource


class TileState(Enum):
    READY = "ready"
    LOADING = "loading"
    NO_COVERAGE = "no coverage"
    NO_MAP = "no map"


@dataclass(frozen=True)
class TileLookup:
    """What the holder has for a position: a tile (READY) or the reason there is none.

    ``wait_s`` is how long the lookup spent cutting or waiting for the tile (0 when one was in memory).
    """

    state: TileState
    tile: MapTile | None
    reason: str = ""
    wait_s: float = 0.0


Cell = tuple[int, int]


class _Cut:
    """The tile of one grid cell, cut around its centre (lat, lon): queued, running, then done with a tile or a
    failure."""

    def __init__(self, cell: Cell, lat: float, lon: float, radius_m: float) -> None:
        self.cell, self.lat, self.lon, self.radius_m = cell, lat, lon, radius_m
        self.tile: MapTile | None = None
        self.failure = ""
        self.done = False
        self.finished_at = math.inf


class TileHolder:
    """Holds the last ``capacity`` tiles; cuts a frame's tile on demand, the next ones on its loader thread.

    ``open_source`` opens the map (it may take seconds for a large file and may raise
    :class:`~mapval_ros.errors.MapvalError`); it is called once, on the loader thread.
    """

    def __init__(
        self,
        open_source: Callable[[], TileSource],
        tile_radius_m: float,
        reach_m: float,
        prefetch_m: float,
        capacity: int = 8,
        retry_s: float = 5.0,
    ) -> None:
        if not (reach_m > 0 and prefetch_m >= 0 and tile_radius_m > 0):
            raise ValueError(
                f"need tile_radius_m ({tile_radius_m}) > 0, reach_m ({reach_m}) > 0, prefetch_m ({prefetch_m}) >= 0"
            )
        self.tile_radius_m = float(tile_radius_m)
        self.reach_m = float(reach_m)
        self.prefetch_m = float(prefetch_m)
        self.retry_s = float(retry_s)
        self._open_source = open_source
        self._cond = threading.Condition()
        self._source: TileSource | None = None
        self._grid: TileGrid | None = None  # laid when the map is open
        self._source_error = ""
        self._held: RecentTiles[_Cut] = RecentTiles(capacity)  # done cuts
        self._queued: list[_Cut] = []  # the next cuts for the loader thread (a newer prefetch replaces them)
        self._running: list[_Cut] = []  # cuts in progress, on the loader thread or on a frame's thread
        self._fixes: list[tuple[float, float]] = []  # the last two prefetched at, the newest last
        self._ahead: list[Cell] = []  # the cells prefetched for the newest
        self._closed = False
        self.loads = 0
        self.waits = 0
        self.wait_seconds = 0.0
        self._thread = threading.Thread(target=self._loader, name="mapval-tile", daemon=True)
        self._thread.start()

    @property
    def tile(self) -> MapTile | None:
        """The most recently used tile (None before the first)."""
        with self._cond:
            return next((cut.tile for cut in self._held if cut.tile is not None), None)

    @property
    def map_error(self) -> str:
        """Why the map could not be opened ("" while opening or when open)."""
        return self._source_error

    # -- the loader thread ------------------------------------------------------------------------
    def _loader(self) -> None:
        try:
            source = self._open_source()
            grid = TileGrid(source.bbox)
        except (MapvalError, OSError, ValueError) as exc:
            with self._cond:
                self._source_error = str(exc) or type(exc).__name__
                self._cond.notify_all()
            return
        with self._cond:
            self._source, self._grid = source, grid
            self._queue_prefetch()  # for the fixes that came while the map opened
            self._cond.notify_all()
        while True:
            with self._cond:
                while not self._queued and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                cut = self._queued.pop(0)
                self._running.append(cut)
            self._cut(cut)

    def _cut(self, cut: _Cut) -> None:
        """Cut the tile of ``cut`` (registered as running) and hold it; on any thread, without the lock."""
        failure, tile, source = "", None, self._source
        assert source is not None  # opened before the first cut is taken
        try:
            tile = source.tile(cut.lat, cut.lon, cut.radius_m)
            if len(tile) == 0 and cut.radius_m < self.tile_radius_m:  # no road in view: is there a map here?
                cut.radius_m = self.tile_radius_m
                tile = source.tile(cut.lat, cut.lon, cut.radius_m)
        except (MapvalError, ValueError) as exc:
            failure = f"no map coverage at {cut.lat:.6f}, {cut.lon:.6f}: {exc}"
        except Exception as exc:  # noqa: BLE001 - a cut left running would hold every frame there; say why instead
            failure = f"cutting the map tile at {cut.lat:.6f}, {cut.lon:.6f} failed: {type(exc).__name__}: {exc}"
        with self._cond:
            cut.tile, cut.failure, cut.done, cut.finished_at = tile, failure, True, time.monotonic()
            self._running.remove(cut)
            if tile is not None:
                self.loads += 1
            self._held.add(cut)
            self._cond.notify_all()

    # -- lookups (lock held) ----------------------------------------------------------------------
    def _new_cut(self, cell: Cell) -> _Cut:
        assert self._grid is not None
        return _Cut(cell, *self._grid.centre(cell), self._grid.radius_m(self.reach_m))

    def _held_for(self, cell: Cell) -> _Cut | None:
        now = time.monotonic()
        for cut in self._held:
            if cut.tile is None and now - cut.finished_at >= self.retry_s:
                self._held.remove(cut)  # a failed cut is tried again after retry_s
            elif cut.cell == cell:
                return cut
        return None

    def _pending_for(self, cell: Cell) -> _Cut | None:
        return next((cut for cut in (*self._running, *self._queued) if cut.cell == cell), None)

    def _cells_ahead(self) -> list[Cell]:
        """The cells of the newest fix and, on the line from the fix before (when within ``prefetch_m``: a drive)
        through it, of the next ``prefetch_m``."""
        assert self._grid is not None
        frame, step = self._grid.frame, 0.5 * self._grid.cell_m
        x, y = frame.point_to_local(*self._fixes[-1])
        px, py = frame.point_to_local(*self._fixes[0])
        moved = math.hypot(x - px, y - py)
        points = [(x, y)]
        if 0 < moved <= self.prefetch_m:
            ahead = [min(k * step, self.prefetch_m) for k in range(1, math.ceil(self.prefetch_m / step) + 1)]
            points += [(x + d * (x - px) / moved, y + d * (y - py) / moved) for d in ahead]
        return list(dict.fromkeys(self._grid.local_cell(*point) for point in points))

    def _queue_prefetch(self) -> None:
        if self._source_error or self._grid is None or not self._fixes:
            return
        cells = self._cells_ahead()
        if cells == self._ahead:  # the cells of the fix before: held, on the way, or tried
            return
        self._ahead = cells
        have = {cut.cell for cut in (*self._held, *self._running)}
        queued = {cut.cell: cut for cut in self._queued}
        self._queued = [queued.get(cell) or self._new_cut(cell) for cell in cells if cell not in have]
        if self._queued:
            self._cond.notify_all()

    def _answer(self, cut: _Cut, lat: float, lon: float, wait_s: float) -> TileLookup:
        if cut in self._held:  # a burst of newer cuts may have pushed it out
            self._held.use(cut)
        if cut.tile is None:
            return TileLookup(TileState.NO_COVERAGE, None, cut.failure, wait_s)
        if len(cut.tile) == 0:
            return TileLookup(
                TileState.NO_COVERAGE,
                None,
                f"no map coverage at {lat:.6f}, {lon:.6f}: no roads "
                f"within {cut.radius_m:g} m of {cut.lat:.6f}, {cut.lon:.6f} in the map",
                wait_s,
            )
        return TileLookup(TileState.READY, cut.tile, "", wait_s)

    # -- the public calls -------------------------------------------------------------------------
    def prefetch(self, lat: float, lon: float) -> None:
        """Cut the tiles of the fix's cell and of the cells ahead on the loader thread, unless held or on the way."""
        with self._cond:
            self._fixes = [*self._fixes[-1:], (lat, lon)]
            self._queue_prefetch()

    def tile_for(self, lat: float, lon: float, wait_s: float) -> TileLookup:
        """The tile to validate a frame at (lat, lon) with: from memory, else cut now or waited for (≤ ``wait_s``)."""
        start = time.perf_counter()
        with self._cond:
            if self._source_error:
                return TileLookup(TileState.NO_MAP, None, f"no map: {self._source_error}")
            held = self._held_for(self._grid.cell(lat, lon)) if self._grid is not None else None
            if held is not None:
                return self._answer(held, lat, lon, 0.0)
            self.waits += 1
            outcome = self._wait_or_claim(lat, lon, time.monotonic() + wait_s, wait_s)
        if isinstance(outcome, _Cut) and not outcome.done:
            self._cut(outcome)
        with self._cond:
            waited = time.perf_counter() - start
            self.wait_seconds += waited
            if isinstance(outcome, TileLookup):
                return replace(outcome, wait_s=waited)
            return self._answer(outcome, lat, lon, waited)

    def _wait_or_claim(self, lat: float, lon: float, deadline: float, wait_s: float) -> _Cut | TileLookup:
        """(Lock held.) The cell's done cut, one this thread is now to cut, or why there is none in time."""
        while True:
            if self._source_error:
                return TileLookup(TileState.NO_MAP, None, f"no map: {self._source_error}")
            if self._grid is not None:
                cell = self._grid.cell(lat, lon)
                held = self._held_for(cell)
                if held is not None:
                    return held
                pending = self._pending_for(cell)
                if pending is None or pending in self._queued:  # nobody is cutting it yet: this thread does
                    cut = pending or self._new_cut(cell)
                    if cut in self._queued:
                        self._queued.remove(cut)
                    self._running.append(cut)
                    return cut
            left = deadline - time.monotonic()
            if left <= 0:
                what = "the map file is still opening" if self._grid is None else "its tile is still being cut"
                return TileLookup(
                    TileState.LOADING, None, f"map tile not ready after {wait_s:g} s (tile_wait_s): {what}"
                )
            self._cond.wait(left)

    def wait_idle(self, timeout: float) -> bool:
        """Block until no cut is queued or running and the map is open or failed: ``validate --bag`` waits on it
        after each fix (:mod:`mapval_ros.bag.offline`), so the tile a frame needs is cut before the frame is
        judged, as the node's loader, running beside the stream, has it in time online."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._queued or self._running or (self._grid is None and not self._source_error):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


def map_opener(path: str, map_format: str) -> Callable[[], TileSource]:
    """What the tile holder opens the map with. The file is opened here, before the node spins: a map that
    is missing or unreadable stops the start (MapError) instead of leaving a node that can never validate.
    An empty ``map_file`` means no map and stays a diagnostic, like a tile that fails to load later."""
    if not path:

        def no_map() -> TileSource:
            raise MapError("parameter map_file is empty")

        return no_map
    source = open_map(Path(path), map_format=map_format)
    return lambda: source
