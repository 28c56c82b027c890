"""The CPU a study's workers take for the same tasks on the process pool and on a local Dask cluster: Dask's own.

    python bench/study_workers_bench.py [--data /tmp/mapval_study_bench] [--rounds 2]

After ``study_bench.py`` (on its 72-frame tree in ``--data``): the study is run
once on the pool (2 workers) with its tasks recorded (both passes: 72 frames,
then 2 × 36 from the first pass's views); then, per round, each executor runs
those tasks on fresh workers: the pool, a local cluster with Dask's defaults and
the study's own local cluster (:func:`~mapval_ros.study.executors.local_config`).
Per executor: the workers' CPU (this process's children, psutil) for start-up and
the first 2 tasks, then per task for all of them, then per second idle, and the
CPU of this process beside (on Dask it holds the scheduler, nannies and client).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import time
from pathlib import Path

import cv2
import psutil
from study_bench import study_args

from mapval_ros.cli import main as mapval
from mapval_ros.study import executors

IDLE_S = 5.0
EXECUTORS = ("process", "dask (Dask's defaults)", "dask (the study's)")


def record_tasks(tree: Path, out: Path) -> list[tuple]:
    """The (config, tasks) of every pass of the study of ``tree`` (run once, on the pool)."""
    calls = []
    run = executors.Workers.run

    def recording(self, config, tasks, stopped):
        calls.append((config, list(tasks)))
        yield from run(self, config, tasks, stopped)

    executors.Workers.run = recording
    try:
        assert mapval(study_args(tree, out, 2)) == 0
    finally:
        executors.Workers.run = run
    return calls


def _cpu() -> tuple[float, float]:
    """CPU seconds of this process's children (the workers) and of this process."""
    workers = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            times = child.cpu_times()
        except psutil.NoSuchProcess:
            continue
        workers += times.user + times.system
    own = resource.getrusage(resource.RUSAGE_SELF)
    return workers, own.ru_utime + own.ru_stime


def measure(executor: str, calls: list[tuple]) -> str:
    start = _cpu()
    cluster = None
    if executor.startswith("dask (Dask's"):
        from distributed import LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    kind = "process" if executor == "process" else "dask"
    first_config, first_tasks = calls[0]
    with executors.Workers(kind, 2, cluster.scheduler_address if cluster is not None else None) as workers:
        list(workers.run(first_config, [], lambda: False))  # starts a cluster (a pool starts with its tasks)
        if cluster is not None:  # as the study does on its own cluster: OpenCV on one thread a worker
            workers._client.run(cv2.setNumThreads, 1)
        list(workers.run(first_config, first_tasks[:2], lambda: False))
        warm = _cpu()
        n = 0
        for config, tasks in calls:
            n += sum(1 for _ in workers.run(config, tasks, lambda: False))
        done = _cpu()
        time.sleep(IDLE_S)
        idle = _cpu()
    if cluster is not None:
        cluster.close()
    return (
        f"{executor}: start-up and 2 tasks {warm[0] - start[0]:.1f} s; {n} tasks "
        f"{1e3 * (done[0] - warm[0]) / n:.1f} ms a task (this process {1e3 * (done[1] - warm[1]) / n:.1f}); "
        f"idle {1e3 * (idle[0] - done[0]) / IDLE_S / 2:.1f} ms/s a worker (this process "
        f"{1e3 * (idle[1] - done[1]) / IDLE_S:.1f}); load {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/mapval_study_bench"), help="study_bench.py's folder")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    out = args.data / "report_workers_bench"
    shutil.rmtree(out, ignore_errors=True)
    calls = record_tasks(args.data / "full", out)
    print(f"tasks: {' + '.join(str(len(tasks)) for _, tasks in calls)}", flush=True)
    for _ in range(args.rounds):
        for executor in EXECUTORS:
            print(measure(executor, calls), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
