"""Each studied frame on a map repaired from the *other* frames: the ground truth the false-alarm-rate thresholds
are fit on when the study repairs the map.

Studied again on the map repaired from all its frames, a drive fits that map
better than a new drive over the same roads will: the repair learnt each
frame's own offsets and widths. Thresholds fit there sit too high, and the next
drive, judged on the same ``repaired.osm``, is alarmed more often than the chosen
rate (``bench/calibration_bench.py`` measures both). So the frames are split
into the cross-validation's folds of sequences
(:func:`~.calibration.folds_of`), and each fold is studied on a map repaired
from the other folds' frames, as a new drive meets ``repaired.osm``. The
repairs from four fifths of the frames fit a little worse than the one from
all: the thresholds err low, on the side of fewer false alarms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..dataset import FrameRef
from .calibration import folds_of, sequence_of
from .config import StudyConfig
from .record import FrameRecord
from .repair import repair_map

#: Where the held-out repairs and their frames are stored, one folder per fold.
HELD_OUT_DIR = "held_out"

#: Studies frames on a config into a folder: their records, or the exit code when stopped.
Compute = Callable[[StudyConfig, Sequence[FrameRef], Path], list[FrameRecord] | int]


def held_out_records(
    config: StudyConfig, frames: Sequence[FrameRef], given: list[FrameRecord], out: Path, compute: Compute
) -> list[FrameRecord] | int | None:
    """The studied frames, each fold on the map (``config``'s) repaired from the other folds' ``given`` records;
    None with fewer than two sequences (nothing to hold out), the exit code when stopped."""
    studied = sorted((r for r in given if r.studied), key=lambda r: r.frame)
    fold, k = folds_of(np.array([sequence_of(r.frame) for r in studied], dtype=object))
    if k < 2:
        return None
    records: list[FrameRecord] = []
    for held in range(k):
        folder = out / HELD_OUT_DIR / f"fold_{held}"
        folder.mkdir(parents=True, exist_ok=True)
        repaired = repair_map(
            config, frames, [r for r, f in zip(studied, fold, strict=True) if f != held], folder, only_map=True
        )
        names = {r.frame for r, f in zip(studied, fold, strict=True) if f == held}
        computed = compute(replace(config, maps=(repaired.path,)), [f for f in frames if f.name in names], folder)
        if isinstance(computed, int):
            return computed
        records += computed
    return records
