"""Waiting for events, never for time: a condition with a timeout, a line of a process's output, a held phase.

A test that sleeps a guessed while and then checks (or signals) passes on the
machine it was written on and fails on a faster or a busier one. These helpers
wait for the event itself and give up only after a generous timeout, which a
passing run never reaches: the timeout says how long is surely broken, not how
long the work takes.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import IO

from mapval_ros.phases import ANNOUNCE, VARIABLE

#: How long a test waits for an event that comes in well under a second on a quiet machine.
TIMEOUT_S = 120.0
#: How often :func:`wait_until` looks again: how soon it notices, not what it waits for.
POLL_S = 0.01


def wait_until(
    condition: Callable[[], object], what: str, timeout: float = TIMEOUT_S, process: subprocess.Popen | None = None
) -> None:
    """Return once ``condition()`` is true; fail after ``timeout`` s, or as soon as ``process`` has ended."""
    deadline = time.monotonic() + timeout
    while not condition():
        if process is not None and process.poll() is not None:
            raise AssertionError(f"the process ended (exit {process.returncode}) before {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(POLL_S)


class Lines:
    """A text stream read on a thread of its own, line by line, so a test can wait for a line with a timeout."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self.closed = False
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self.closed = True
            self._cond.notify_all()

    def take(self, text: str, timeout: float = TIMEOUT_S) -> str:
        """The first line containing ``text``, once it has come, taken out of :attr:`lines`; fails at the end."""
        with self._cond:
            found = self._cond.wait_for(
                lambda: self.closed or any(text in line for line in self.lines), timeout=timeout
            )
            for i, line in enumerate(self.lines):
                if text in line:
                    return self.lines.pop(i)
            state = "the stream ended" if found else f"timed out after {timeout} s"
            raise AssertionError(f"{state} without a line containing {text!r}: {self.lines}")

    def all(self, timeout: float = TIMEOUT_S) -> list[str]:
        """Every line, once the stream has ended."""
        self._thread.join(timeout)
        assert not self._thread.is_alive(), f"the stream is still open after {timeout} s"
        return self.lines


def held_at(phase: str, args: list[str], **popen) -> tuple[subprocess.Popen, Lines]:
    """``mapval ARGS`` held at ``phase`` (mapval_ros/phases.py), once it is there: the process and its stderr.

    Its stderr is read as it comes (wait for the process, not ``communicate``); the phase's own line is taken out.
    """
    env = dict(popen.pop("env", os.environ), **{VARIABLE: phase})
    process = subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", *args],
        stdout=popen.pop("stdout", subprocess.DEVNULL),
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        **popen,
    )
    stderr = Lines(process.stderr)  # type: ignore[arg-type]
    try:
        stderr.take(ANNOUNCE + phase)
    except AssertionError:
        process.kill()
        process.wait()
        raise
    return process, stderr


class ShiftedClock:
    """The ``time`` of one module under test, moved on by hand (pytest's monkeypatch puts it back).

    A rule about time (retry after retry_s, a stream silent for silent_s) is tested by moving the module's
    clock past the limit, not by sleeping until it has passed.
    """

    def __init__(self, monkeypatch, module: object) -> None:
        self.offset = 0.0
        monkeypatch.setattr(module, "time", self)

    def advance(self, seconds: float) -> None:
        self.offset += seconds

    def monotonic(self) -> float:
        return time.monotonic() + self.offset

    def perf_counter(self) -> float:
        return time.perf_counter() + self.offset

    def __getattr__(self, name: str) -> object:
        return getattr(time, name)


class WatchedCondition(threading.Condition):
    """A Condition that tells when a thread has begun to wait on it, so a test acts only once a waiter is blocked."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__(lock)
        self.waiting = threading.Event()

    def wait(self, timeout: float | None = None) -> bool:
        self.waiting.set()  # the lock is still held: whatever the test does under it comes after the wait began
        return super().wait(timeout)
