"""The converter's worker processes: results in order, errors raised where asked, no respawning."""

from __future__ import annotations

import multiprocessing
import operator
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _datasets import make_dataset
from _paths import PROJECT_ROOT
from mapval_ros.bag.workers import OrderedWorkers, WorkerError


@pytest.fixture
def workers():
    pool = OrderedWorkers(multiprocessing.get_context("forkserver"), 2, int)  # int(): an initializer that does nothing
    yield pool
    pool.terminate()


def test_workers_return_results_in_order_and_raise_errors(workers: OrderedWorkers) -> None:
    for i in range(7):
        workers.submit(operator.mul, i, i)
    assert [workers.result() for _ in range(7)] == [i * i for i in range(7)]
    workers.submit(int, "not a number")
    workers.submit(operator.add, 1, 2)
    with pytest.raises(ValueError, match="not a number"):
        workers.result()
    assert workers.result() == 3  # an error in one job leaves the worker serving
    workers.close()


def test_a_dead_worker_is_an_error_not_a_hang(workers: OrderedWorkers) -> None:
    workers.submit(os._exit, 3)
    with pytest.raises(WorkerError, match="exit code 3"):
        workers.result()


def test_unguarded_script_fails_instead_of_respawning_workers(tmp_path: Path) -> None:
    """A script that converts at import time: every worker re-runs it; that must end in an error, quickly."""
    make_dataset(tmp_path / "cs", frames=2)
    runs = tmp_path / "runs"
    runs.mkdir()
    script = tmp_path / "unguarded.py"
    script.write_text(
        textwrap.dedent(f"""
        import os, pathlib
        from mapval_ros.bag.convert import ConvertOptions, convert
        pathlib.Path({str(runs)!r}, str(os.getpid())).touch()  # one file per run of this script
        convert({str(tmp_path / "cs")!r}, ConvertOptions(out=pathlib.Path({str(tmp_path / "bags")!r})), progress=False)
    """)
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode != 0
    assert "WorkerError" in result.stderr and "__main__" in result.stderr
    assert len(list(runs.iterdir())) <= 3  # the script and at most its two workers, once each
    assert not list((tmp_path / "bags").glob("testcity*"))
