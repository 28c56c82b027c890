"""The map tiles around the vehicle, held in memory, cut ahead of need (no ROS).

Every frame is validated on a tile that covers its view, or says why the map has
none. :meth:`TileHolder.tile_for` answers at once from the tiles in memory when one
covers the camera's view around the pose; when none does, the frame's own tile is
cut on the spot (its time: docs/benchmarks.md, *Map*), or, when the loader thread is
already cutting it, waited for, at most ``wait_s``. Skipping a frame to spare it
that wait would buy nothing.

The loader thread opens the map file once and cuts tiles ahead of need, around
each fix (:meth:`TileHolder.prefetch`, called as fixes arrive, usually before their
frame does) that the tiles in memory do not cover with ``prefetch_m`` to spare:

- a fix on a tile in memory, within ``prefetch_m`` of the edge of what it covers:
  a drive. The next tile, of ``tile_radius_m``, is cut around it, so the drive
  finds it in memory before the old one stops covering the view;
- a fix at a place no tile in memory covers: a replay jumping hundreds of metres,
  or the first fix. The tile cut there just covers the view
  (``view_radius_m`` + ``FIRST_MARGIN_M``): it is a fraction of the work of a full
  tile in a city, and all a replay's frame needs. Should the vehicle then drive
  on, its next fix is on that tile and brings the full one.

The last ``capacity`` tiles are kept: frames still queued for an earlier place
keep theirs. A tile is usable at a position when the circle of ``view_radius_m``
(the reach of the bird's-eye view) around it lies inside the tile. A
``tile_radius_m`` tile without any road means the map has no coverage there (a
small tile without roads is cut again at the full radius to tell); a cut that
fails is retried after ``retry_s`` seconds, not on every frame.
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
from ..geo import ground_distance_m
from ..map import open_map
from ..map.tile import MapTile
from ..map.tile_cache import RecentTiles, TileCutter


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


#: How far beyond the view a tile cut at a new place reaches (m): half a second at 20 m/s, while
#: the full tile of a drive that starts there is cut.
FIRST_MARGIN_M = 10.0


class _Cut:
    """One tile of ``radius_m`` cut around (lat, lon): queued, running, then done with a tile or a failure."""

    def __init__(self, lat: float, lon: float, radius_m: float) -> None:
        self.lat, self.lon, self.radius_m = lat, lon, radius_m
        self.tile: MapTile | None = None
        self.failure = ""
        self.done = False
        self.finished_at = math.inf

    def covers(self, lat: float, lon: float, radius_m: float) -> bool:
        """Whether the circle of ``radius_m`` around (lat, lon) lies inside this cut's tile (as MapTile.covers)."""
        return ground_distance_m(self.lat, self.lon, lat, lon) + radius_m <= self.radius_m


class TileHolder:
    """Holds the last ``capacity`` tiles; cuts a frame's tile on demand, the next ones on its loader thread.

    ``open_source`` opens the map (it may take seconds for a large file and may raise
    :class:`~mapval_ros.errors.MapvalError`); it is called once, on the loader thread.
    """

    def __init__(
        self,
        open_source: Callable[[], TileCutter],
        tile_radius_m: float,
        view_radius_m: float,
        prefetch_m: float,
        capacity: int = 8,
        retry_s: float = 5.0,
    ) -> None:
        if not (view_radius_m > 0 and prefetch_m >= 0 and tile_radius_m > view_radius_m + prefetch_m):
            raise ValueError(
                f"need tile_radius_m ({tile_radius_m}) > view_radius_m ({view_radius_m}) + "
                f"prefetch_m ({prefetch_m}) >= 0"
            )
        self.tile_radius_m = float(tile_radius_m)
        self.view_radius_m = float(view_radius_m)
        self.prefetch_m = float(prefetch_m)
        self.first_radius_m = min(self.view_radius_m + FIRST_MARGIN_M, self.tile_radius_m)
        self.retry_s = float(retry_s)
        self._open_source = open_source
        self._cond = threading.Condition()
        self._source: TileCutter | None = None
        self._source_error = ""
        self._held: RecentTiles[_Cut] = RecentTiles(capacity)  # done cuts
        self._queued: _Cut | None = None  # the next cut for the loader thread (a newer prefetch replaces it)
        self._running: list[_Cut] = []  # cuts in progress, on the loader thread or on a frame's thread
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
        except (MapvalError, OSError, ValueError) as exc:
            with self._cond:
                self._source_error = str(exc) or type(exc).__name__
                self._cond.notify_all()
            return
        with self._cond:
            self._source = source
            self._cond.notify_all()
        while True:
            with self._cond:
                while self._queued is None and not self._closed:
                    self._cond.wait()
                cut = self._queued
                if self._closed or cut is None:  # woken with a cut queued, or closed
                    return
                self._queued = None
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
    def _held_covering(self, lat: float, lon: float, radius_m: float) -> _Cut | None:
        now = time.monotonic()
        for cut in self._held:
            if cut.tile is None and now - cut.finished_at >= self.retry_s:
                self._held.remove(cut)  # a failed cut is tried again after retry_s
            elif cut.covers(lat, lon, radius_m):
                return cut
        return None

    def _pending_covering(self, lat: float, lon: float, radius_m: float) -> _Cut | None:
        for cut in (*self._running, *([self._queued] if self._queued else [])):
            if cut.covers(lat, lon, radius_m):
                return cut
        return None

    def _covering(self, lat: float, lon: float, radius_m: float) -> _Cut | None:
        return self._held_covering(lat, lon, radius_m) or self._pending_covering(lat, lon, radius_m)

    def _queue_prefetch(self, lat: float, lon: float) -> None:
        if self._source_error or self._covering(lat, lon, self.view_radius_m + self.prefetch_m):
            return
        driving = self._covering(lat, lon, self.view_radius_m) is not None  # on a tile, nearing its edge
        self._queued = _Cut(lat, lon, self.tile_radius_m if driving else self.first_radius_m)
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
        """Cut the tile around (lat, lon) on the loader thread unless one in memory or on the way covers it."""
        with self._cond:
            self._queue_prefetch(lat, lon)

    def tile_for(self, lat: float, lon: float, wait_s: float) -> TileLookup:
        """The tile to validate a frame at (lat, lon) with: from memory, else cut now or waited for (≤ ``wait_s``)."""
        start = time.perf_counter()
        with self._cond:
            if self._source_error:
                return TileLookup(TileState.NO_MAP, None, f"no map: {self._source_error}")
            held = self._held_covering(lat, lon, self.view_radius_m)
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
        """(Lock held.) A done cut covering the view, one this thread is now to cut, or why there is none in time."""
        while True:
            if self._source_error:
                return TileLookup(TileState.NO_MAP, None, f"no map: {self._source_error}")
            held = self._held_covering(lat, lon, self.view_radius_m)
            if held is not None:
                return held
            if self._source is not None:
                pending = self._pending_covering(lat, lon, self.view_radius_m)
                if pending is None or pending is self._queued:  # nobody is cutting it yet: this thread does
                    cut = pending or _Cut(lat, lon, self.first_radius_m)
                    if cut is self._queued:
                        self._queued = None
                    self._running.append(cut)
                    return cut
            left = deadline - time.monotonic()
            if left <= 0:
                what = "the map file is still opening" if self._source is None else "its tile is still being cut"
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
            while self._queued is not None or self._running or (self._source is None and not self._source_error):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


def map_opener(path: str, map_format: str) -> Callable[[], TileCutter]:
    """What the tile holder opens the map with. The file is opened here, before the node spins: a map that
    is missing or unreadable stops the start (MapError) instead of leaving a node that can never validate.
    An empty ``map_file`` means no map and stays a diagnostic, like a tile that fails to load later."""
    if not path:

        def no_map() -> TileCutter:
            raise MapError("parameter map_file is empty")

        return no_map
    source = open_map(Path(path), map_format=map_format)
    return lambda: source
