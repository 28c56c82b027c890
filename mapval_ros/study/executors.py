"""Where the frames are computed: in this process, on a process pool (default), or on a Dask cluster.

Every executor runs the same task, :func:`~.frame.measure_frame`, and hands each
record (with the frame's views) back to this process as it finishes, where it is stored at once. At most a
few tasks per worker are in flight, so a stop (SIGINT/SIGTERM, checked between
records) waits only for those. Workers ignore SIGINT (a Ctrl-C in the terminal
reaches the whole process group; the parent decides) and run OpenCV on one
thread each, as there is one worker per core.

Dask (``--executor dask``): without ``--scheduler`` a ``LocalCluster`` of
``--workers`` single-threaded processes; with it, the cluster at that address,
whose workers must import mapval_ros and read the dataset, maps and predictions
at the same paths.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import cv2

from ..dataset import FrameRef
from ..errors import ParameterError
from .config import StudyConfig
from .frame import FrameViews, Measured, measure_frame

EXECUTORS = ("process", "dask")
#: Tasks in flight per worker: enough to keep a worker busy while the parent stores a record.
IN_FLIGHT_PER_WORKER = 2

#: A frame, its prediction file and, on a second pass, its views of the first.
Task = tuple[FrameRef, str | None, FrameViews | None]


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


def check(executor: str, workers: int, scheduler: str | None) -> None:
    """Raise ConfigError for options that cannot run (before anything is written)."""
    if executor not in EXECUTORS:
        raise ParameterError("executor", f"must be one of {', '.join(EXECUTORS)}, not {executor!r}")
    if workers < 1:
        raise ParameterError("workers", f"must be at least 1, got {workers}")
    if executor != "dask" and scheduler is not None:
        raise ParameterError("scheduler", "is the address of a Dask scheduler: it needs the dask executor")


def run_tasks(
    config: StudyConfig,
    tasks: Sequence[Task],
    executor: str,
    workers: int,
    scheduler: str | None,
    stopped: Callable[[], bool],
) -> Iterator[Measured]:
    """The records (and views) of ``tasks`` in the order they finish; stops submitting once ``stopped()`` says so."""
    check(executor, workers, scheduler)
    if executor == "dask":
        yield from _dask(config, tasks, workers, scheduler, stopped)
    elif workers == 1:
        for task in tasks:
            if stopped():
                return
            yield measure_frame(config, *task)
    else:
        yield from _pool(config, tasks, workers, stopped)


def _pool(config: StudyConfig, tasks: Sequence[Task], workers: int, stopped: Callable[[], bool]) -> Iterator[Measured]:
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init) as pool:
        pending = iter(tasks)
        running: set = set()
        try:
            while True:
                while not stopped() and len(running) < IN_FLIGHT_PER_WORKER * workers:
                    task = next(pending, None)
                    if task is None:
                        break
                    running.add(pool.submit(measure_frame, config, *task))
                if not running:
                    return
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        finally:
            for future in running:
                future.cancel()


def _dask(
    config: StudyConfig, tasks: Sequence[Task], workers: int, scheduler: str | None, stopped: Callable[[], bool]
) -> Iterator[Measured]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise ParameterError(
            "executor", f"dask needs the study extra (pip install 'mapval_ros[study]'): {exc}"
        ) from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        with Client(scheduler or cluster) as client:
            if cluster is not None:
                client.run(cv2.setNumThreads, 1)
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            pending = iter(tasks)
            queue = as_completed()
            in_flight = 0
            while True:
                while not stopped() and in_flight < IN_FLIGHT_PER_WORKER * n_workers:
                    task = next(pending, None)
                    if task is None:
                        break
                    queue.add(client.submit(measure_frame, config, *task, pure=False))
                    in_flight += 1
                if in_flight == 0:
                    return
                future = next(queue)
                in_flight -= 1
                yield future.result()
    finally:
        if cluster is not None:
            cluster.close()
