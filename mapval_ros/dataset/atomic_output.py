"""Outputs that appear whole or not at all, and runs that stop between items on SIGINT/SIGTERM.

:class:`AtomicOutput` writes to a hidden temporary file beside the destination
and renames it over the destination only when the writer commits: a failed run
(an error, a full disk, no item written) leaves an existing output as it was and
no half-written file. A run killed outright (SIGKILL) leaves its temporary file;
the next output to the same name removes those of processes no longer alive.

:class:`StopSignals` turns SIGINT and SIGTERM into a flag the writer's loop
checks between items, so the item in progress is finished and only complete
items are ever written; the writer then decides to commit what is done (and
says so) or not. A second signal interrupts at once.
"""

from __future__ import annotations

import glob
import os
import signal
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import IO, Any

from ..errors import ConfigError
from ..phases import phase

#: What ``signal.signal`` takes and returns: a handler, SIG_DFL/SIG_IGN, or None (set outside Python).
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None

_SUFFIX = ".partial"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class AtomicOutput:
    """A text file written under a temporary name in the destination's folder, renamed into place by :meth:`commit`.

    Use as a context manager; leaving it without :meth:`commit` removes the
    temporary file. The temporary name (``.<name>.<pid>.<random>.partial``)
    carries the writer's process id, so stale ones of dead processes can be told apart.
    """

    def __init__(self, path: str | Path, newline: str | None = "") -> None:
        self.path = Path(path)
        self.newline = newline
        self._file: IO[str] | None = None  # open from __enter__ on
        self.tmp: Path | None = None
        self.committed = False

    @property
    def file(self) -> IO[str]:
        """The temporary file to write (inside the ``with`` block only)."""
        if self._file is None:
            raise RuntimeError(f"{self.path}: AtomicOutput.file is there inside its with block only")
        return self._file

    def __enter__(self) -> AtomicOutput:
        folder = self.path.parent
        if not folder.is_dir():
            raise ConfigError(f"{self.path}: directory {folder} does not exist")
        if self.path.is_dir():
            raise ConfigError(f"{self.path}: is a directory; give a file name")
        self._remove_stale()
        try:
            fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.{os.getpid()}.", suffix=_SUFFIX, dir=folder)
        except OSError as exc:
            raise ConfigError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.tmp = Path(name)
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it 0600; the output gets the mode a plain open gives
        self._file = os.fdopen(fd, "w", newline=self.newline, encoding="utf-8")
        return self

    def _remove_stale(self) -> None:
        for stale in self.path.parent.glob(f".{glob.escape(self.path.name)}.*{_SUFFIX}"):
            pid = stale.name[len(self.path.name) + 2 :].split(".", 1)[0]
            if pid.isdigit() and not _alive(int(pid)):
                stale.unlink(missing_ok=True)

    def commit(self) -> None:
        """Flush to disk and rename over the destination (an OSError, e.g. a full disk, leaves the old output)."""
        assert self.tmp is not None
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()
        os.replace(self.tmp, self.path)
        self.committed = True

    def __exit__(self, *exc: object) -> None:
        if self.committed or self._file is None or self.tmp is None:
            return
        try:
            self._file.close()
        except OSError:
            pass  # a full disk fails the final flush too; the file goes either way
        self.tmp.unlink(missing_ok=True)


class StopSignals:
    """While active (a context manager, main thread only), SIGINT and SIGTERM set :attr:`received` instead of stopping.

    A second signal raises KeyboardInterrupt at once. Outside the main thread
    (where Python cannot install handlers) it does nothing and signals act as usual.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, _Handler] = {}

    @property
    def name(self) -> str:
        return signal.Signals(self.received).name if self.received is not None else ""

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process ended by it."""
        return 128 + int(self.received or 0)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
            phase("stop_signals")
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
