"""The executors give the same frames.csv; a stopped study resumes without recomputing what is done."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from _study import Generated
from _waiting import wait_until
from mapval_ros.cli import main
from mapval_ros.study import executors
from mapval_ros.study.config import StudyConfig


@pytest.fixture(scope="module")
def dask_cluster():
    """A Dask cluster in this process (threads): no worker processes to leave behind, closed after the module."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None)
    try:
        yield cluster
    finally:
        cluster.close()


def test_process_pool_and_dask_give_the_same_frames_csv(
    clean: Generated, clean_report: Path, tmp_path: Path, dask_cluster
) -> None:
    pool = tmp_path / "pool"
    dask = tmp_path / "dask"
    assert main(clean.study_args(pool, "--workers", "2", "--examples", "0")) == 0
    assert (
        main(
            clean.study_args(
                dask, "--executor", "dask", "--scheduler", dask_cluster.scheduler_address, "--examples", "0"
            )
        )
        == 0
    )
    serial = (clean_report / "frames.csv").read_bytes()
    assert (pool / "frames.csv").read_bytes() == serial
    assert (dask / "frames.csv").read_bytes() == serial
    assert (dask / "thresholds.yaml").read_text() == (clean_report / "thresholds.yaml").read_text()


def _marked(variable: str) -> list[int]:
    """The processes whose environment holds ``variable`` (``NAME=value``): a command's and all it started."""
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if variable.encode() in environ.read_bytes().split(b"\0"):
                found.append(int(environ.parent.name))
        except OSError:  # gone, or not ours
            continue
    return found


def test_a_local_dask_cluster_gives_the_same_frames_csv_and_leaves_no_process_behind(
    clean: Generated, clean_report: Path, tmp_path: Path
) -> None:
    pytest.importorskip("distributed")
    mark = f"MAPVAL_TEST_MARK={os.getpid()}-{tmp_path.name}"
    out = tmp_path / "dask"
    args = [*clean.study_args(out, "--executor", "dask", "--workers", "2", "--examples", "0")]
    env = {**os.environ, "MAPVAL_TEST_MARK": mark.split("=", 1)[1]}
    proc = subprocess.Popen([sys.executable, "-m", "mapval_ros", *args], env=env, stderr=subprocess.PIPE, text=True)
    wait_until(lambda: len(_marked(mark)) >= 3, "the command and its two workers", process=proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert (out / "frames.csv").read_bytes() == (clean_report / "frames.csv").read_bytes()
    assert _marked(mark) == []  # scheduler, nannies and workers all ended with the command


def test_a_local_dask_clusters_workers_run_without_dasks_profiler_and_malloc_trim() -> None:
    """What a local cluster's workers are started with (:func:`executors.local_config`): what the defaults cost
    is in docs/benchmarks.md."""
    pytest.importorskip("distributed")
    import dask

    with executors.Workers("dask", 1, None) as workers:
        unused = Path("unused")
        assert list(workers.run(StudyConfig(unused, unused, ()), [], lambda: False)) == []  # starts the cluster
        settings = workers._client.run(
            lambda: (
                os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                os.environ.get("OMP_NUM_THREADS"),
                dask.config.get("distributed.worker.profile.enabled"),
            )
        )
    assert list(settings.values()) == [(None, "1", False)]


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def test_a_study_stopped_halfway_resumes_without_recomputing_finished_frames(
    clean: Generated, clean_report: Path, tmp_path: Path
) -> None:
    out = tmp_path / "report"
    args = [sys.executable, "-m", "mapval_ros", *clean.study_args(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # 5 of its 26 frames stored: the other 21 are still to do when the SIGINT comes
    wait_until(lambda: len(_lines(out / "frames.jsonl")) >= 1 + 5, "five frames stored", process=proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "run again with --resume" in err
    first = _lines(out / "frames.jsonl")
    total = len(clean.truth)
    assert 1 + 5 <= len(first) < 1 + total
    assert not (out / "frames.csv").exists()  # no report from half a study

    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 2 and "pass --resume" in again.stderr

    resumed = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"({len(first) - 1} resumed)" in resumed.stdout
    lines = _lines(out / "frames.jsonl")
    assert lines[: len(first)] == first  # what was done is kept as it was
    names = [json.loads(line)["frame"] for line in lines[1:]]
    assert sorted(names) == sorted(clean.truth) and len(names) == total  # each frame computed once
    assert (out / "frames.csv").read_bytes() == (clean_report / "frames.csv").read_bytes()


def test_resuming_with_other_options_is_refused(clean: Generated, tmp_path: Path, capsys) -> None:
    out = tmp_path / "report"
    assert main(clean.study_args(out, "--city", "darmstadt", "--examples", "0")) == 0
    assert main(clean.study_args(out, "--resume", "--examples", "0")) == 0  # nothing to do: reports again
    assert main(clean.study_args(out, "--resume", "--occluders", "paper")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("mapval study: error:") and "occluders" in err[-1]


def test_a_cut_last_line_is_computed_again(clean: Generated, clean_report: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    out.mkdir()
    lines = _lines(clean_report / "frames.jsonl")
    (out / "frames.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][: len(lines[4]) // 2])
    assert main(clean.study_args(out, "--resume", "--examples", "0")) == 0
    assert (out / "frames.csv").read_bytes() == (clean_report / "frames.csv").read_bytes()
    assert len(_lines(out / "frames.jsonl")) == len(lines)
    assert os.path.getsize(out / "frames.jsonl") > 0


@pytest.mark.parametrize(("n", "slots", "size"), [(26, 4, executors.DASK_BATCH), (5, 4, 1), (12, 4, 3), (0, 4, 1)])
def test_dask_batches_cover_every_task_once_in_order_and_leave_no_worker_idle(n: int, slots: int, size: int) -> None:
    tasks = list(range(n))
    batches = list(executors._batches(tasks, slots))
    assert [t for batch in batches for t in batch] == tasks
    assert all(len(batch) == size for batch in batches[:-1]) and len(batches) >= min(n, slots)
