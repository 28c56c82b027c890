"""A small terminal progress bar (tqdm is not a dependency).

It draws only when the stream is a terminal, so logs and CI output stay clean;
the caller prints its own summary at the end either way.
"""

from __future__ import annotations

import sys
import time
from typing import IO


class Progress:
    """Counts items and redraws one line at most ten times a second: ``label  n/total  rate/s  eta``."""

    def __init__(self, total: int | None, label: str = "", unit: str = "frames", stream: IO[str] | None = None) -> None:
        self.total = total
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.count = 0
        self.start = time.monotonic()
        self._last_draw = 0.0

    @property
    def rate(self) -> float:
        elapsed = time.monotonic() - self.start
        return self.count / elapsed if elapsed > 0 else 0.0

    def update(self, n: int = 1, note: str = "") -> None:
        self.count += n
        now = time.monotonic()
        if self.enabled and (now - self._last_draw >= 0.1 or self.count == self.total):
            self._last_draw = now
            self._draw(note)

    def _draw(self, note: str) -> None:
        rate = self.rate
        if self.total:
            width = 24
            filled = int(width * self.count / self.total)
            eta = (self.total - self.count) / rate if rate > 0 else float("nan")
            text = (
                f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.count}/{self.total} "
                f"{rate:.1f} {self.unit}/s eta {eta:.0f}s {note}"
            )
        else:
            text = f"\r{self.label} {self.count} {self.unit} {rate:.1f} {self.unit}/s {note}"
        self.stream.write(text[:160].ljust(80))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
