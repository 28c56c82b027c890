"""mapval convert when things go wrong: Ctrl-C, a full disk, no decodable frame, a run killed outright before.

Real processes and real signals: the command is started as a user starts it,
in a session of its own so that a Ctrl-C can go to its whole process group, as
a terminal sends it (the workers and the forkserver get it too).
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _datasets import make_dataset
from _waiting import TIMEOUT_S, held_at, wait_until
from mapval_ros import cli
from mapval_ros.bag.convert import convert
from mapval_ros.bag.options import BagError, ConvertOptions
from mapval_ros.bag.partial import LOCK_FILE, PartialBag


@pytest.fixture(scope="module")
def big_dataset(tmp_path_factory) -> Path:
    """Enough frames that a conversion runs for a few seconds."""
    root = tmp_path_factory.mktemp("failures") / "cs"
    make_dataset(root, frames=150, size=(512, 256))
    return root


def _args(root: Path, out: Path, *extra: str) -> list[str]:
    return ["convert", "--cityscapes", str(root), "--out", str(out), *extra]


def _start(root: Path, out: Path, *extra: str, **popen) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", *_args(root, out, *extra)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **popen,
    )


def _wait_for_writing(process: subprocess.Popen, out: Path) -> None:
    """Until the partial bag has bytes in it (the dataset is big enough that the conversion is still going then)."""

    def writing() -> bool:
        partial = list(out.glob(".testcity.*.partial/testcity/*.mcap")) if out.is_dir() else []
        return bool(partial) and partial[0].stat().st_size > 0

    wait_until(writing, "the partial bag to have bytes in it", process=process)


@pytest.mark.parametrize("to_group", [False, True], ids=["to the process", "to its process group"])
def test_ctrl_c_while_writing_leaves_no_bag_and_one_line(big_dataset: Path, tmp_path: Path, to_group: bool) -> None:
    out, temp = tmp_path / "bags", tmp_path / "tmp"
    temp.mkdir()
    process = _start(big_dataset, out, env={**os.environ, "TMPDIR": str(temp)})
    _wait_for_writing(process, out)
    (os.killpg if to_group else os.kill)(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130 and stderr == "mapval convert: interrupted\n", stderr
    assert list(out.iterdir()) == [] and list(temp.iterdir()) == []  # nor the forkserver's pymp-* folder


@pytest.mark.parametrize("phase", ["imports", "planning", "workers"])
def test_ctrl_c_while_starting_is_one_line(big_dataset: Path, tmp_path: Path, phase: str) -> None:
    """Whenever the Ctrl-C comes (Ctrl-C held back while importing, planning, workers coming up), one line and
    nothing left. The command is held at each phase (mapval_ros/phases.py) until the Ctrl-C has come."""
    out = tmp_path / "bags"
    process, stderr = held_at(phase, _args(big_dataset, out), start_new_session=True)
    os.killpg(process.pid, signal.SIGINT)
    process.wait(timeout=TIMEOUT_S)
    lines = stderr.all()
    assert process.returncode == 130 and len(lines) == 1 and lines[0].endswith(": interrupted\n"), lines
    assert not out.exists() or list(out.iterdir()) == []


def test_a_full_disk_is_one_line_exit_1_and_no_partial(big_dataset: Path, tmp_path: Path) -> None:
    """The file-size limit makes writes fail as a full disk does (EFBIG instead of ENOSPC, the same path)."""

    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (8 << 20, 8 << 20))

    out = tmp_path / "bags"
    process = _start(big_dataset, out, preexec_fn=small_disk)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 1, stderr
    assert len(stderr.splitlines()) == 1 and f"cannot write the bag {out / 'testcity'}" in stderr, stderr
    assert list(out.iterdir()) == []


def test_no_decodable_frame_is_an_error_not_an_empty_bag(tmp_path: Path) -> None:
    root = tmp_path / "cs"
    make_dataset(root, frames=3)
    for label in (root / "gtFine").rglob("*.png"):
        data = label.read_bytes()
        label.write_bytes(data[:33] + bytes(len(data) - 33))  # its header whole (planning passes), no image data
    with pytest.raises(BagError, match="no frame could be converted, no bag written"):
        convert(root, ConvertOptions(out=tmp_path / "bags"), progress=False)
    assert list((tmp_path / "bags").iterdir()) == []
    result = subprocess.run(
        [sys.executable, "-m", "mapval_ros", "convert", "--cityscapes", str(root), "--out", str(tmp_path / "cli")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
    assert list((tmp_path / "cli").iterdir()) == []


def test_partials_of_killed_runs_are_removed_live_and_foreign_ones_left(big_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "bags"
    # SIGKILL: no cleanup can run, so its multiprocessing pymp-* folder stays too: in tmp_path, not /tmp.
    process = _start(big_dataset, out, env={**os.environ, "TMPDIR": str(tmp_path)})
    _wait_for_writing(process, out)
    process.kill()
    process.communicate(timeout=60)
    [dead] = list(out.glob(".testcity.*.partial"))
    assert (dead / LOCK_FILE).is_file()
    live = PartialBag(out / "othercity")  # held by this process, as by a conversion still running
    foreign = out / ".something.partial"
    foreign.mkdir()
    (foreign / "data").write_bytes(b"x" * 3_000_000)
    try:
        warnings: list[str] = []
        [summary] = convert(big_dataset, ConvertOptions(out=out, images="none"), warn=warnings.append, progress=False)
        assert summary.frames == 150 and not dead.exists()
        assert live.dir.is_dir() and foreign.is_dir()
        assert any(f"removed 1 partial bag folder(s) of interrupted conversions from {out}" in w for w in warnings)
        assert any(str(foreign) in w and "3.0 MB" in w and "left in place" in w for w in warnings)
        assert len(warnings) == 2
    finally:
        live.remove()


def test_a_bag_being_replaced_when_the_run_was_killed_is_put_back(tmp_path: Path) -> None:
    """A kill between moving the old bag aside (--force) and the new one in: the old one is not lost."""
    root = tmp_path / "cs"
    make_dataset(root, frames=2)
    out = tmp_path / "bags"
    convert(root, ConvertOptions(out=out, images="none"), progress=False)
    old = (out / "testcity" / "testcity.mcap").read_bytes()
    # The state such a kill leaves, made by a process that then dies: the old bag inside its partial
    # folder, nothing at the destination.
    subprocess.run(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
        import os, pathlib
        from mapval_ros.bag.partial import PartialBag
        partial = PartialBag(pathlib.Path({str(out / "testcity")!r}))
        pathlib.Path({str(out / "testcity")!r}).rename(partial.dir / "replaced")
        os._exit(0)
    """),
        ],
        check=True,
        timeout=60,
    )
    warnings: list[str] = []
    with pytest.raises(BagError, match="use force to overwrite"):  # the old bag is back, so without force it refuses
        convert(root, ConvertOptions(out=out), warn=warnings.append, progress=False)
    assert (out / "testcity" / "testcity.mcap").read_bytes() == old
    assert sorted(p.name for p in out.iterdir()) == ["testcity"]
    [said] = [w for w in warnings if f"put back {out / 'testcity'}" in w]
    # In the library's terms; the command line names the option by its flag.
    assert said.endswith("which a conversion with force was replacing")
    flagged = cli.worded(said, argparse.Namespace(force=False))
    assert flagged == said.replace("with force was", "with --force was")
