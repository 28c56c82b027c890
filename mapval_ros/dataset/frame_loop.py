"""The loop every run over frames shares: work through the items, skip the bad ones, stop on a signal, commit whole.

A run (``mapval validate``, ``mapval localize``, a bag's messages) computes one
result per item and writes it to one or more files. The loop owns what they all
must get the same way:

- an item whose work raises :class:`~mapval_ros.errors.MapvalError` is skipped:
  the caller hears of it (``on_skip``) and the skips are counted per reason (the
  error's class), so one unusable frame never ends the run;
- SIGINT or SIGTERM stop the run after the item in progress (:class:`StopSignals`),
  so only whole items are written;
- the outputs (:class:`~.atomic_output.AtomicOutput`) are committed together when
  at least one item was done and the run was not broken by an exception, and are
  not written at all otherwise.

The work of an item (``process``) is kept apart from writing its result: a skip
then leaves no row of a half-done item. The loop prints nothing; the caller words
what happened from the :class:`LoopSummary` (it knows its command and its units).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence, Sized
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TypeVar

from ..errors import MapvalError
from ..progress import Progress
from ..signals import StopSignals
from .atomic_output import AtomicOutput

T = TypeVar("T")
R = TypeVar("R")


@dataclass
class LoopSummary:
    """What a run did: items done and skipped (per reason), the signal that stopped it, what was written."""

    #: The outputs in the order given, committed or not (:attr:`committed`).
    paths: tuple[Path, ...]
    #: Items in the run, when the caller's iterable knows its length (a list of frames does, a bag stream need not).
    total: int | None = None
    done: int = 0
    #: Skipped items per reason: the class name of the MapvalError that made each unusable.
    skipped: Counter[str] = field(default_factory=Counter)
    #: The signal that stopped the run (``"SIGTERM"``), ``""`` when it ran through.
    stopped_by: str = ""
    #: 128 + the signal number when stopped (as a shell reports it), else 0.
    exit_code: int = 0
    committed: bool = False

    @property
    def n_skipped(self) -> int:
        return sum(self.skipped.values())

    @property
    def reasons(self) -> str:
        """The skips as ``"2 DatasetError, 1 MapError"`` (by reason name), ``""`` when there were none."""
        return ", ".join(f"{n} {reason}" for reason, n in sorted(self.skipped.items()))


class FrameLoop:
    """The outputs of one run, open while the ``with`` block lasts; :meth:`run` yields each item's result to write.

    ``label`` names the run on the progress bar. Leaving the block normally
    commits every output if an item was done; leaving it by an exception (a
    second signal, a full disk) or with nothing done writes none. Read
    :attr:`summary` after the block.
    """

    def __init__(self, paths: Sequence[Path], label: str = "") -> None:
        self.label = label
        self.summary = LoopSummary(tuple(paths))
        self._outputs: list[AtomicOutput] = []
        self._stop: StopSignals | None = None
        self._stack = ExitStack()

    @property
    def files(self) -> list[IO[str]]:
        """The outputs' temporary files, in the order of the paths given (inside the ``with`` block)."""
        return [out.file for out in self._outputs]

    @property
    def stopping(self) -> bool:
        """Whether a stop signal has come: for a caller that waits on other processes for its next item."""
        return self._stop is not None and self._stop.received is not None

    def __enter__(self) -> FrameLoop:
        with ExitStack() as stack:
            self._outputs = [stack.enter_context(AtomicOutput(path)) for path in self.summary.paths]
            self._stop = stack.enter_context(StopSignals())
            self._stack = stack.pop_all()
        return self

    def run(
        self,
        items: Iterable[T],
        process: Callable[[T], R],
        on_skip: Callable[[T, MapvalError], None],
    ) -> Iterator[tuple[T, R]]:
        """Each item with its result, for the caller to write; stops early on a signal, skips items that raise.

        An item counts as done when it is handed out: the caller writes it before
        asking for the next.
        """
        stop = self._stop
        if stop is None:
            raise RuntimeError("FrameLoop.run works inside its with block only")
        summary = self.summary
        summary.total = len(items) if isinstance(items, Sized) else None
        bar = Progress(summary.total, label=self.label)
        try:
            for item in items:
                if stop.received is not None:
                    break
                try:
                    result = process(item)
                except MapvalError as exc:
                    summary.skipped[type(exc).__name__] += 1
                    on_skip(item, exc)
                    bar.update(note=f"{summary.n_skipped} skipped")
                    continue
                summary.done += 1
                yield item, result
                bar.update()
        finally:
            bar.close()
        if stop.received is not None:
            summary.stopped_by = stop.name
            summary.exit_code = stop.exit_code

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        with self._stack:
            if exc_type is None and self.summary.done:
                for out in self._outputs:
                    out.commit()
                self.summary.committed = True
