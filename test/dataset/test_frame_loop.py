"""The frame loop on plain items: skips counted per reason, a signal stops after the item in progress, commit whole."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from mapval_ros.dataset.frame_loop import FrameLoop
from mapval_ros.errors import ConfigError, DatasetError, MapvalError

OLD = "an earlier run's output\n"


def _square(n: int) -> int:
    if n % 3 == 0:
        raise DatasetError(f"{n} is unusable")
    if n == 4:
        raise ConfigError("four is misconfigured")
    return n * n


def _run(paths: list[Path], items, process=_square) -> tuple[FrameLoop, list[tuple[int, MapvalError]]]:
    skips: list[tuple[int, MapvalError]] = []
    with FrameLoop(paths, label="test") as loop:
        for item, result in loop.run(items, process, lambda item, exc: skips.append((item, exc))):
            for file in loop.files:
                file.write(f"{item},{result}\n")
    return loop, skips


def test_items_that_raise_are_skipped_per_reason_and_the_rest_committed_to_every_output(tmp_path):
    paths = [tmp_path / "a.csv", tmp_path / "b.csv"]
    loop, skips = _run(paths, range(1, 8))
    summary = loop.summary
    assert (summary.total, summary.done, summary.committed) == (7, 4, True)
    assert (summary.stopped_by, summary.exit_code) == ("", 0)
    assert summary.skipped == {"DatasetError": 2, "ConfigError": 1} and summary.n_skipped == 3
    assert summary.reasons == "1 ConfigError, 2 DatasetError"
    assert [item for item, _ in skips] == [3, 4, 6] and "four is misconfigured" in str(skips[1][1])
    for path in paths:
        assert path.read_text() == "1,1\n2,4\n5,25\n7,49\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv"]


def test_nothing_done_writes_nothing_and_leaves_the_old_output(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text(OLD)
    loop, skips = _run([out], [3, 6, 9])
    assert loop.summary.done == 0 and not loop.summary.committed and len(skips) == 3
    assert out.read_text() == OLD and [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_an_iterator_of_unknown_length_runs_too(tmp_path):
    loop, _ = _run([tmp_path / "out.csv"], iter([1, 2]))
    assert loop.summary.total is None and loop.summary.done == 2


def test_a_signal_stops_after_the_item_in_progress_and_keeps_the_items_done(tmp_path):
    out = tmp_path / "out.csv"
    seen: list[int] = []

    def work(n: int) -> int:
        seen.append(n)
        if n == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives while item 2 is in progress
        return n

    loop, _ = _run([out], [1, 2, 5, 7], work)
    summary = loop.summary
    assert seen == [1, 2] and summary.done == 2 and summary.committed
    assert (summary.stopped_by, summary.exit_code) == ("SIGTERM", 143)
    assert out.read_text() == "1,1\n2,2\n"
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_an_error_that_is_no_skip_ends_the_run_without_writing(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text(OLD)

    def broken(n: int) -> int:
        if n == 2:
            raise RuntimeError("a bug, not a bad frame")
        return n

    with pytest.raises(RuntimeError):
        _run([out], [1, 2, 3], broken)
    assert out.read_text() == OLD and [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_run_is_for_inside_the_with_block(tmp_path):
    loop = FrameLoop([tmp_path / "out.csv"])
    with pytest.raises(RuntimeError, match="inside its with block"):
        next(loop.run([1], _square, lambda item, exc: None))
