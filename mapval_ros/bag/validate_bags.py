"""Several recorded bags validated offline, one process per bag at a time (``mapval validate --bag``'s ``--workers``).

A bag is a sequence (the alarms debounce over its frames in order), so the unit of
work is a bag: each worker process opens the map once and validates whole bags
(:class:`~mapval_ros.bag.offline.BagRun`), returning their rows in full; the results
come back in the order the bags were given. A stop (SIGINT or SIGTERM to the caller)
is an event the workers check between frames: each returns the frames it has done,
marked as stopped. Workers ignore SIGINT themselves, so a Ctrl-C to the process group
reaches only the caller, which decides.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from ..errors import MapvalError
from ..map import open_map
from ..map.tile_cache import TileSource
from ..runtime.settings import Settings
from .offline import BagRun, FrameRow
from .recording import Recording, is_bag

#: The map of each (path, format) a process has opened: a worker validating several bags opens it once.
_SOURCES: dict[tuple[Path, str], TileSource] = {}
#: Set by the caller to stop the workers (given to each worker process when it starts).
_STOP: Any = None


@dataclass(frozen=True)
class BagJob:
    """One bag to validate, with its settings (the node's parameters for it) and where its overlays go."""

    path: Path
    settings: Settings
    map_file: Path
    map_format: str
    topics: dict[str, str]
    overlays: Path | None = None


@dataclass
class BagResult:
    """A bag's frames, what could not be read of it (one line, "" when nothing), or why it could not be read at all
    (the error itself, so that its caller words the parameters it names)."""

    path: Path
    rows: list[FrameRow] = field(default_factory=list)
    loss: str = ""
    error: MapvalError | None = None
    stopped: bool = False


def find_bags(paths: list[Path]) -> list[Path]:
    """Each path that is a bag, and the bags directly inside each path that is a folder of bags, in name order."""
    found: list[Path] = []
    for path in paths:
        if is_bag(path):
            found.append(path)
        elif path.is_dir() and (inside := sorted(p for p in path.iterdir() if is_bag(p))):
            found += inside
        else:
            raise MapvalError(
                f"{{bag}} {path}: not a bag (rosbag2 folder, .mcap, .db3 or .bag) nor a folder of bags",
                parameters=("bag",),
            )
    return found


def _source(map_file: Path, map_format: str) -> TileSource:
    key = (map_file, map_format)
    if key not in _SOURCES:
        _SOURCES[key] = open_map(map_file, map_format=map_format)
    return _SOURCES[key]


def bag_frames(job: BagJob, result: BagResult) -> Iterator[Callable[[], FrameRow]]:
    """Every frame of one bag as the call that validates it (:meth:`BagRun.frames`); ``result`` gets what could not
    be read (a bag that cannot be read at all: why)."""
    try:
        recording = Recording(job.path)
        source = _source(job.map_file, job.map_format)
        yield from BagRun(recording, job.settings, lambda: source, job.topics, job.overlays).frames()
        result.loss = recording.loss
    except MapvalError as exc:
        result.error = exc


def _given(row: FrameRow) -> FrameRow:
    return row


def _start_worker(stop: Any) -> None:
    """A worker ignores SIGINT (its caller decides) and runs OpenCV on one thread: one worker per core."""
    global _STOP
    import cv2

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    _STOP = stop


def _work(job: BagJob) -> BagResult:
    """A whole bag in a worker process, up to the frame in progress when the caller stops."""
    result = BagResult(job.path)
    for validate in bag_frames(job, result):
        result.rows.append(validate())
        if _STOP is not None and _STOP.is_set():
            result.stopped = True
            break
    return result


def validate_bags(
    jobs: list[BagJob], workers: int, on_bag: Callable[[BagResult], None], stopping: Callable[[], bool]
) -> Iterator[Callable[[], FrameRow]]:
    """Every frame of every bag in order, as the call that gives its row (call each before asking for the next);
    ``on_bag`` hears of each bag done (without its rows). In one process each call validates its frame; with
    ``workers`` > 1 and several bags, that many processes validate whole bags at once and the calls hand their
    rows over; closing the iterator, or ``stopping()`` turning true while a bag is awaited, stops the workers
    after their frame in progress."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            result = BagResult(job.path)
            yield from bag_frames(job, result)
            on_bag(result)
        return
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__])  # imported once in the server, not again in each worker
    stop = context.Event()
    with ProcessPoolExecutor(min(workers, len(jobs)), context, initializer=_start_worker, initargs=(stop,)) as pool:
        futures = [pool.submit(_work, job) for job in jobs]
        try:
            for job, future in zip(jobs, futures, strict=True):
                while True:
                    try:
                        result = future.result(timeout=0.2)
                        break
                    except TimeoutError:
                        if stopping():
                            stop.set()
                    except BrokenProcessPool as exc:  # killed from outside, out of memory: the machine, exit 1
                        raise ChildProcessError(f"a worker process died validating {job.path}: {exc}") from None
                yield from (partial(_given, row) for row in result.rows)
                result.rows = []
                on_bag(result)
                if result.stopped:
                    return
        finally:
            stop.set()
            for future in futures:
                future.cancel()
