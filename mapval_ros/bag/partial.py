"""Nothing half-written: a bag is written into a hidden folder beside its destination and renamed into place.

``<out>/.<city>.XXXX.partial/`` holds the bag while it is written; an error or
Ctrl-C removes it. A conversion killed outright (SIGKILL, a power cut) cannot
remove it, so each partial folder holds a lock file that its conversion keeps
locked (``flock``) while it runs: the kernel drops the lock when the process
dies, however it dies. A later conversion into the same folder removes the
partial folders whose lock is free (dead conversions of ours) and leaves
those still locked (running) alone; a partial folder without the lock file is
not known to be ours, so it is only reported, with its size.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

LOCK_FILE = ".mapval-convert.lock"
_SUFFIX = ".partial"
#: Where a bag replaced with --force waits until the new one is in place.
_REPLACED = "replaced"


class PartialBag:
    """A partial folder for the bag at ``dest``, locked by this process until :meth:`remove`."""

    def __init__(self, dest: Path) -> None:
        self.dest = dest
        self.dir = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=_SUFFIX, dir=dest.parent))
        self._lock = -1
        try:
            # Locked before it gets its name, so that no cleaner ever sees our lock file unlocked.
            unnamed = self.dir / (LOCK_FILE + ".new")
            self._lock = os.open(unnamed, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
            fcntl.flock(self._lock, fcntl.LOCK_EX)
            os.write(self._lock, f"{dest.name}\n".encode())
            unnamed.rename(self.dir / LOCK_FILE)
        except BaseException:
            self.remove()
            raise

    def commit(self, bag_dir: Path) -> None:
        """Put the complete bag ``bag_dir`` (inside this folder) at the destination, replacing what is there."""
        if self.dest.exists():  # only with --force (checked before starting)
            self.dest.rename(self.dir / _REPLACED)
        bag_dir.rename(self.dest)

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
        if self._lock >= 0:
            os.close(self._lock)
            self._lock = -1


@dataclass(frozen=True)
class StalePartial:
    path: Path
    size_bytes: int
    ours: bool  # made by a conversion of ours that has died: removed
    restored: Path | None = None  # the bag it was replacing, put back at its place


def clean_stale_partials(out: Path) -> list[StalePartial]:
    """Remove the partial folders in ``out`` left by dead conversions; return them and the unknown ones."""
    found = []
    for folder in sorted(out.glob(f".*{_SUFFIX}")):
        if not folder.is_dir():
            continue
        lock_path = folder / LOCK_FILE
        if not lock_path.is_file():
            found.append(StalePartial(folder, _size(folder), ours=False))
            continue
        try:
            lock = os.open(lock_path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # a conversion that is still running
            size = _size(folder)
            restored = _restore_replaced(folder, out, lock_path.read_text().strip())
            shutil.rmtree(folder, ignore_errors=True)
            found.append(StalePartial(folder, size, ours=True, restored=restored))
        finally:
            os.close(lock)
    return found


def _restore_replaced(folder: Path, out: Path, name: str) -> Path | None:
    """A conversion with --force killed between moving the old bag aside and the new one in: put the old one back."""
    replaced = folder / _REPLACED
    if replaced.is_dir() and name and Path(name).name == name and not (out / name).exists():
        replaced.rename(out / name)
        return out / name
    return None


def _size(folder: Path) -> int:
    total = 0
    for path in folder.rglob("*"):
        try:
            if path.is_file():
                total += path.stat().st_size
        except OSError:
            pass
    return total
