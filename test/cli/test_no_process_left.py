"""A command leaves nothing behind once it has exited: no worker, forkserver or resource tracker running, no
temporary file (multiprocessing's ``pymp-*`` folder, which holds the forkserver's listener socket).

The command runs as the leader of a session of its own, so whatever it started,
however it was started, is in that session; once the command has exited, /proc
must hold no process of the session. Its ``TMPDIR`` is a folder of its own, empty
again once it has exited (only a kill, which no cleanup outlives, may leave one).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from _datasets import make_dataset


def session_of(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:  # gone meanwhile
        return None
    return int(stat.rsplit(")", 1)[1].split()[3])  # after the name: state, ppid, pgrp, session


def left_in_session(session: int) -> list[str]:
    """The command lines of the processes of ``session``."""
    left = []
    for entry in os.listdir("/proc"):
        if entry.isdigit() and session_of(int(entry)) == session:
            try:
                left.append(Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:200])
            except OSError:
                pass
    return left


def run_alone(temp: Path, *args: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """``mapval ARGS`` as a session leader with ``temp`` (created) as its TMPDIR: its result, and what is left of its
    session after it exited."""
    temp.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, "TMPDIR": str(temp)},
    )
    out, err = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), left_in_session(proc.pid)


def test_convert_leaves_no_worker_forkserver_or_temporary_file(tmp_path: Path) -> None:
    make_dataset(tmp_path / "cs", frames=2)
    temp = tmp_path / "tmp"
    result, left = run_alone(temp, "convert", "--cityscapes", str(tmp_path / "cs"), "--out", str(tmp_path / "bags"))
    assert result.returncode == 0, result.stderr
    assert "2 frames" in result.stdout  # the workers did run
    assert left == [] and list(temp.iterdir()) == []


def test_a_process_left_in_the_session_is_seen() -> None:
    """The check can fail: a command whose child outlives it is caught."""
    child = "import sys; sys.stdin.read()"
    proc = subprocess.Popen(
        [sys.executable, "-c", f"import subprocess, sys; subprocess.Popen([sys.executable, '-c', {child!r}])"],
        stdin=subprocess.PIPE,
        start_new_session=True,
    )
    proc.wait(timeout=60)
    try:
        assert any(child in line for line in left_in_session(proc.pid))
    finally:
        assert proc.stdin is not None
        proc.stdin.close()  # the grandchild shares this pipe: its read ends, and so does it
