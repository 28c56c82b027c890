"""Outputs that appear whole or not at all.

:class:`AtomicOutput` writes to a hidden temporary file beside the destination
and renames it over the destination only when the writer commits: a failed run
(an error, a full disk, no item written) leaves an existing output as it was and
no half-written file. A run killed outright (SIGKILL) leaves its temporary file;
the next output to the same name removes those of processes no longer alive.
A run that stops on a signal (:class:`~mapval_ros.signals.StopSignals`) decides
to commit what it has done or not.
"""

from __future__ import annotations

import glob
import os
import tempfile
from pathlib import Path
from typing import IO

from ..errors import ConfigError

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
