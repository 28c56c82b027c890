"""How the commands that run over frames word a :class:`~mapval_ros.dataset.frame_loop.LoopSummary`.

The loop reports numbers; the command says them in its own verb ("validated",
"localized"), the same way for each command, so a user reads one form of "stopped"
and one of "nothing done".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from ..errors import DatasetError

if TYPE_CHECKING:  # the loop's module reads images; ``--help`` imports none of it
    from ..dataset.frame_loop import LoopSummary


def written(summary: LoopSummary) -> str:
    """The outputs as ``a.csv and b.csv``."""
    return " and ".join(str(path) for path in summary.paths)


def stopped(summary: LoopSummary, verb: str) -> str:
    """``stopped by SIGTERM: out.csv holds the 3 frames validated of 6, the rest are missing`` (or nothing written)."""
    if not summary.done:
        return f"stopped by {summary.stopped_by}: no frame {verb}, {written(summary)} not written"
    hold = "holds" if len(summary.paths) == 1 else "hold"
    of = f" of {summary.total}" if summary.total is not None else ""
    return (
        f"stopped by {summary.stopped_by}: {written(summary)} {hold} the {summary.done} frames {verb}{of}, "
        "the rest are missing"
    )


def none_done(summary: LoopSummary, verb: str, selection: str) -> str:
    """``no frame of split 'val' could be validated (6 skipped: 6 DatasetError); out.csv not written``."""
    return (
        f"no frame of {selection} could be {verb} ({summary.n_skipped} skipped: {summary.reasons}); "
        f"{written(summary)} not written"
    )


def skips(summary: LoopSummary) -> str:
    """``skipped 2 of 6 frames (2 DatasetError)``, for a run that did some frames and skipped others."""
    of = f" of {summary.total}" if summary.total is not None else ""
    return f"skipped {summary.n_skipped}{of} frames ({summary.reasons})"


def conclude(summary: LoopSummary, verb: str, selection: str, warn: Callable[[str], None]) -> int | None:
    """Say how the run ended: the exit code when a signal stopped it, None when it ran through (skips warned).

    Raises DatasetError when no frame was done: a run that wrote nothing failed.
    """
    if summary.stopped_by:
        warn(stopped(summary, verb))
        return summary.exit_code
    if not summary.done:
        raise DatasetError(none_done(summary, verb, selection))
    if summary.n_skipped:
        warn(skips(summary))
    return None
