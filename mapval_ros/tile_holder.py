"""The map tile around the vehicle, held in memory and replaced in the background (no ROS).

A frame must never wait for the map. The holder answers :meth:`TileHolder.lookup`
at once: the tile in memory when it covers the camera's view around the vehicle,
otherwise no tile and the reason ("map tile loading", "no map: ..."). Loading runs
on one background thread: opening the map file once, then cutting a tile of
``tile_radius_m`` around the vehicle whenever the vehicle comes within
``prefetch_m`` of the edge of the current tile's usable area, so the next tile is
normally in memory before the old one stops covering the view.

A tile is usable at a position when the circle of ``view_radius_m`` (the reach of
the bird's-eye view) around it lies inside the tile (:meth:`MapTile.covers`).
"""
from __future__ import annotations

import math
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from enum import Enum
from typing import Callable, Protocol

from .errors import MapvalError
from .map.tile import MapTile


class RoadSourceLike(Protocol):
    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile: ...


class TileState(Enum):
    READY = "ready"
    LOADING = "loading"
    NO_COVERAGE = "no coverage"
    NO_MAP = "no map"


@dataclass(frozen=True)
class TileLookup:
    """What the holder has for a position: a tile (READY) or the reason there is none."""

    state: TileState
    tile: MapTile | None
    reason: str = ""


class TileHolder:
    """Holds one :class:`MapTile`; replaces it on a background thread before the vehicle leaves it.

    ``open_source`` opens the map (it may take seconds for a large file and may raise
    :class:`~mapval_ros.errors.MapvalError`); it is called once, on the loader thread.
    A failed tile load is retried after ``retry_s`` seconds, not on every frame.
    """

    def __init__(self, open_source: Callable[[], RoadSourceLike], tile_radius_m: float, view_radius_m: float,
                 prefetch_m: float, retry_s: float = 5.0) -> None:
        if not (view_radius_m > 0 and prefetch_m >= 0 and tile_radius_m > view_radius_m + prefetch_m):
            raise ValueError(f"need tile_radius_m ({tile_radius_m}) > view_radius_m ({view_radius_m}) + "
                             f"prefetch_m ({prefetch_m}) >= 0")
        self.tile_radius_m = float(tile_radius_m)
        self.view_radius_m = float(view_radius_m)
        self.prefetch_m = float(prefetch_m)
        self.retry_s = float(retry_s)
        self._open_source = open_source
        self._lock = threading.Lock()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mapval-tile")
        self._source: RoadSourceLike | None = None
        self._source_error: str = ""
        self._tile: MapTile | None = None
        self._pending: Future | None = None
        self._failed_at = -math.inf
        self._failure = ""
        self.loads = 0
        self.load_seconds: float = math.nan
        self._executor.submit(self._open)

    def _open(self) -> None:
        try:
            source = self._open_source()
        except (MapvalError, OSError, ValueError) as exc:
            with self._lock:
                self._source_error = str(exc) or type(exc).__name__
            return
        with self._lock:
            self._source = source

    @property
    def tile(self) -> MapTile | None:
        return self._tile

    @property
    def map_error(self) -> str:
        """Why the map could not be opened ("" while opening or when open)."""
        return self._source_error

    def lookup(self, lat: float, lon: float) -> TileLookup:
        """The tile to validate a frame at (lat, lon) with, at once; starts a load when one is due."""
        with self._lock:
            if self._source_error:
                return TileLookup(TileState.NO_MAP, None, f"no map: {self._source_error}")
            tile = self._tile
            usable = tile is not None and tile.covers(lat, lon, self.view_radius_m)
            if tile is None or not tile.covers(lat, lon, self.view_radius_m + self.prefetch_m):
                self._start_load(lat, lon)
            if usable:
                return TileLookup(TileState.READY, tile)
            if self._source is None:
                return TileLookup(TileState.LOADING, None, "map tile loading: opening the map file")
            if self._pending is not None:
                return TileLookup(TileState.LOADING, None, "map tile loading")
            if self._failure:
                return TileLookup(TileState.NO_COVERAGE, None, self._failure)
            return TileLookup(TileState.LOADING, None, "map tile loading")

    def _start_load(self, lat: float, lon: float) -> None:
        """Queue a tile load around (lat, lon) unless one is queued or a failure is too recent (lock held)."""
        if self._pending is not None or time.monotonic() - self._failed_at < self.retry_s:
            return
        self._pending = self._executor.submit(self._load, lat, lon)

    def _load(self, lat: float, lon: float) -> None:
        start = time.perf_counter()
        with self._lock:
            source = self._source
        if source is None:  # opening the map failed (loads queue behind the open on this thread)
            with self._lock:
                self._pending = None
            return
        failure = ""
        try:
            tile = source.tile(lat, lon, self.tile_radius_m)
        except (MapvalError, ValueError) as exc:
            failure = f"no map coverage at {lat:.6f}, {lon:.6f}: {exc}"
        else:
            if len(tile) == 0:
                failure = (f"no map coverage at {lat:.6f}, {lon:.6f}: no roads within "
                           f"{self.tile_radius_m:g} m in the map")
        with self._lock:
            self._pending = None
            if failure:
                self._failure = failure
                self._failed_at = time.monotonic()
                self._tile = None
                return
            self._failure = ""
            self._failed_at = -math.inf
            self._tile = tile
            self.loads += 1
            self.load_seconds = time.perf_counter() - start

    def wait_idle(self, timeout: float) -> bool:
        """Block until no load is queued (for tools and tests; the node never calls it)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                idle = self._pending is None and (self._source is not None or self._source_error)
            if idle:
                return True
            time.sleep(0.01)
        return False

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
