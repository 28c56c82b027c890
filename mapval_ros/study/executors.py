"""Where the frames are computed: in this process, on a process pool (default), or on a Dask cluster.

Every executor runs the same task, :func:`~.frame.measure_frame`, and hands each
record (with the frame's views) back to this process as it finishes, where it is stored at once (on Dask
a few frames to a task, :data:`DASK_BATCH`). At most a few tasks per worker are in flight, so a stop
(SIGINT/SIGTERM, checked between tasks) waits only for those. Workers ignore SIGINT (a Ctrl-C in the terminal
reaches the whole process group; the parent decides) and run OpenCV on one
thread each, as there is one worker per core; pool workers keep freed large buffers for reuse
(:mod:`mapval_ros.memory`), as the command's own process does. The workers (pool or local
cluster) are started once for both passes of a study (:class:`Workers`).

Dask (``--executor dask``): without ``--scheduler`` a ``LocalCluster`` of
``--workers`` single-threaded processes, started with :func:`local_config`; with
it, the cluster at that address, whose workers must import mapval_ros and read
the dataset, maps and predictions at the same paths (and cost what a local
cluster's do when started with the same settings, e.g. in their Dask YAML).
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

import cv2

from ..dataset import FrameRef
from ..errors import ParameterError
from ..memory import keep_freed_buffers
from .config import StudyConfig
from .frame import FrameViews, Measured, measure_frame

EXECUTORS = ("process", "dask")
#: Tasks in flight per worker: enough to keep a worker busy while the parent stores a record.
IN_FLIGHT_PER_WORKER = 2

#: Frames to a Dask task: Dask's own CPU comes once a task, ~15 ms of it (its scheduler and messages in this
#: process, the worker's bookkeeping: docs/benchmarks.md) against a frame's 25-70 ms. A task is smaller when
#: there are too few frames to keep every worker busy.
DASK_BATCH = 4

#: A frame, its prediction file and, on a second pass, its views of the first.
Task = tuple[FrameRef, str | None, FrameViews | None]


def measure_frames(config: StudyConfig, tasks: Sequence[Task]) -> list[Measured]:
    """A Dask task: several frames' :func:`~.frame.measure_frame`, Dask's own cost once for them all."""
    return [measure_frame(config, *task) for task in tasks]


def _batches(tasks: Sequence[Task], slots: int) -> Iterator[Sequence[Task]]:
    """``tasks`` in batches of :data:`DASK_BATCH`, fewer when that leaves some of ``slots`` (in flight) empty."""
    size = max(1, min(DASK_BATCH, len(tasks) // slots))
    return (tasks[i : i + size] for i in range(0, len(tasks), size))


def local_config(config: Any) -> dict[str, object]:
    """The Dask settings a local cluster is started with (``config``: ``dask.config``), so that its worker
    costs what a pool worker does for the same task (docs/benchmarks.md, Throughput). Dask's defaults do
    work the study never uses: the statistical profiler wakes each worker's loop every 10 ms and samples a
    running task's stack, for a dashboard the study does not start; the loop's tick (20 ms), the system
    monitor (500 ms: CPU, memory, disk and network, for the dashboard and the scheduler's view of a worker)
    and the memory monitor (100 ms) wake every worker, nanny and the scheduler; ``MALLOC_TRIM_THRESHOLD_`` in
    the workers' environment turns off glibc's adaptive mmap threshold, so each of a frame's large arrays is
    mapped, faulted in and unmapped again (three times a task's system time). Memory is still watched every
    second (a task frees its arrays when it ends); the environment's thread counts (one) are kept."""
    environ = config.get("distributed.nanny.pre-spawn-environ")
    return {
        "distributed.worker.profile.enabled": False,
        "distributed.admin.tick.interval": "1s",
        "distributed.admin.system-monitor.interval": "60s",
        "distributed.worker.memory.monitor-interval": "1s",
        "distributed.nanny.pre-spawn-environ": {k: v for k, v in environ.items() if k != "MALLOC_TRIM_THRESHOLD_"},
    }


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    keep_freed_buffers()


def check(executor: str, workers: int, scheduler: str | None) -> None:
    """Raise ConfigError for options that cannot run (before anything is written)."""
    if executor not in EXECUTORS:
        raise ParameterError("executor", f"must be one of {', '.join(EXECUTORS)}, not {executor!r}")
    if workers < 1:
        raise ParameterError("workers", f"must be at least 1, got {workers}")
    if executor != "dask" and scheduler is not None:
        raise ParameterError("scheduler", "is the address of a Dask scheduler: it needs the dask executor")


class Workers:
    """Where a study's tasks run: started on first use and kept for every pass over the frames (a pool or a
    local cluster takes seconds to start, each worker importing the study), ended by :meth:`close`."""

    def __init__(self, executor: str, workers: int, scheduler: str | None) -> None:
        check(executor, workers, scheduler)
        self.executor, self.workers, self.scheduler = executor, workers, scheduler
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None
        self._cluster: Any = None

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._pool = self._client = self._cluster = None

    def run(self, config: StudyConfig, tasks: Sequence[Task], stopped: Callable[[], bool]) -> Iterator[Measured]:
        """The records (and views) of ``tasks`` in the order they finish; stops submitting once ``stopped()``
        says so."""
        if self.executor == "dask":
            yield from self._dask(config, tasks, stopped)
        elif self.workers == 1:
            for task in tasks:
                if stopped():
                    return
                yield measure_frame(config, *task)
        else:
            if self._pool is None:
                context = multiprocessing.get_context("spawn")
                self._pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_worker_init)
            yield from _pool(self._pool, config, tasks, self.workers, stopped)

    def _dask(self, config: StudyConfig, tasks: Sequence[Task], stopped: Callable[[], bool]) -> Iterator[Measured]:
        try:
            import dask
            from distributed import Client, LocalCluster, as_completed
        except ImportError as exc:
            raise ParameterError(
                "executor", f"dask needs the study extra (pip install 'mapval_ros[study]'): {exc}"
            ) from None
        if self._client is None:
            if self.scheduler is None:
                with dask.config.set(local_config(dask.config)):
                    self._cluster = LocalCluster(
                        n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None
                    )
            self._client = Client(self.scheduler or self._cluster)
            if self._cluster is not None:
                self._client.run(cv2.setNumThreads, 1)
        client = self._client
        slots = IN_FLIGHT_PER_WORKER * max(1, len(client.scheduler_info().get("workers", {})))
        pending = _batches(tasks, slots)
        queue = as_completed()
        in_flight = 0
        while True:
            while not stopped() and in_flight < slots:
                batch = next(pending, None)
                if batch is None:
                    break
                queue.add(client.submit(measure_frames, config, batch, pure=False))
                in_flight += 1
            if in_flight == 0:
                return
            future = next(queue)
            in_flight -= 1
            yield from future.result()


def _pool(
    pool: ProcessPoolExecutor, config: StudyConfig, tasks: Sequence[Task], workers: int, stopped: Callable[[], bool]
) -> Iterator[Measured]:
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
