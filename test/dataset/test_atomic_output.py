"""Outputs appear whole or not at all: ``AtomicOutput`` and the CSVs of validate and localize."""

from __future__ import annotations

import csv
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from _waiting import TIMEOUT_S, held_at, wait_until
from mapval_ros.cli import main
from mapval_ros.dataset.atomic_output import AtomicOutput
from mapval_ros.synth.generate import synthesize

OLD = "an earlier run's output\n"


@pytest.fixture(scope="module")
def town_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("town")
    synthesize(root, frames=6, seed=3, size=(1024, 512))
    return root


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".partial"))


def test_commit_replaces_and_an_error_leaves_the_old_file(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text(OLD)
    with pytest.raises(RuntimeError):
        with AtomicOutput(path) as out:
            out.file.write("half")
            raise RuntimeError("stop")
    assert path.read_text() == OLD and _leftovers(tmp_path) == []
    with AtomicOutput(path) as out:
        out.file.write("new\n")
        assert path.read_text() == OLD  # not visible before the commit
        out.commit()
    assert path.read_text() == "new\n" and _leftovers(tmp_path) == []
    plain = tmp_path / "plain"
    plain.write_text("")
    assert path.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777


def test_a_killed_writers_partial_file_is_removed_by_the_next(tmp_path):
    path = tmp_path / "out.csv"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".out.csv.{dead.stdout.strip()}.abc123.partial"
    stale.write_text("half")
    mine = tmp_path / f".out.csv.{os.getpid()}.zzz.partial"  # a live process's file is left alone
    mine.write_text("busy")
    with AtomicOutput(path) as out:
        out.commit()
    assert not stale.exists() and mine.exists()


@pytest.mark.parametrize("command", ["validate", "localize"])
def test_all_frames_skipped_leaves_an_existing_output(town_root, tmp_path, capsys, command):
    broken = tmp_path / "broken"
    shutil.copytree(town_root, broken)
    shutil.rmtree(broken / "camera")
    out = tmp_path / "out.csv"
    out.write_text(OLD)
    assert main(_args(town_root, out, command=command, dataset=broken)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "not written" in err[-1] and len(err) <= 7  # a warning per frame (6) and the error
    assert out.read_text() == OLD and _leftovers(tmp_path) == []


def _command(town_root: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mapval_ros", *_args(town_root, out, *extra)]


def _args(town_root: Path, out: Path, *extra: str, command: str = "validate", dataset: Path | None = None) -> list[str]:
    """``mapval COMMAND`` on the town (or on ``dataset`` with the town's map) into ``out``."""
    return [
        command,
        "--dataset",
        str(dataset or town_root),
        "--split",
        "val",
        "--map",
        str(town_root / "town.osm"),
        "--out",
        str(out),
        *extra,
    ]


def test_sigterm_keeps_the_frames_done_under_the_final_name_and_says_so(town_root, tmp_path):
    out = tmp_path / "out.csv"
    out.write_text(OLD)
    overlays = tmp_path / "overlays"
    proc = subprocess.Popen(
        _command(town_root, out, "--overlays", str(overlays)), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    wait_until(
        lambda: overlays.is_dir() and any(overlays.glob("*_camera.png")), "the first frame's overlays", process=proc
    )
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert 1 <= len(rows) < 6 and all(row["note"] is not None and row["dice"] for row in rows)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and f"stopped by SIGTERM: {out} holds the {len(rows)} frames validated of 6" in lines[0]
    assert _leftovers(tmp_path) == []


def test_sigterm_before_the_first_frame_leaves_the_old_output(town_root, tmp_path):
    out = tmp_path / "out.csv"
    out.write_text(OLD)
    proc, stderr = held_at("stop_signals", _args(town_root, out))  # SIGTERM now stops after the frame under way
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=TIMEOUT_S)
    lines = stderr.all()
    assert proc.returncode == 143 and len(lines) == 1 and "no frame validated" in lines[0], lines
    assert out.read_text() == OLD and _leftovers(tmp_path) == []


def test_a_full_disk_leaves_the_old_output_and_is_one_line(town_root, tmp_path):
    """The file-size limit makes every write past 600 bytes fail as a full disk does (EFBIG instead of ENOSPC)."""
    out = tmp_path / "out.csv"
    out.write_text(OLD)

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (600, 600))

    result = subprocess.run(_command(town_root, out), capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mapval validate: error:") and "File too large" in lines[0]
    assert out.read_text() == OLD and _leftovers(tmp_path) == []
