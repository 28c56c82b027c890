"""The study's pieces on hand-made numbers: box statistics, error types, curves."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib import cbook

from mapval_ros.study.classify import error_types, reported_below
from mapval_ros.study.config import StudyConfig
from mapval_ros.study.pixels import ratio
from mapval_ros.study.record import FrameRecord
from mapval_ros.study.thresholds import BoxStats, ThresholdSet, kept_frames, threshold_sets


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_statistics_are_matplotlibs(seed: int) -> None:
    values = np.random.default_rng(seed).beta(8, 1, 200)
    values[:5] = [0.2, 0.3, np.nan, 0.1, 0.35]  # outliers and an undefined metric
    ours = BoxStats.of(values)
    theirs = cbook.boxplot_stats(values[np.isfinite(values)], whis=1.5)[0]
    assert ours.n == 199
    for mine, key in (
        (ours.q1, "q1"),
        (ours.median, "med"),
        (ours.q3, "q3"),
        (ours.lower_whisker, "whislo"),
        (ours.upper_whisker, "whishi"),
    ):
        assert mine == pytest.approx(theirs[key]), key


def test_threshold_sets_are_rounded_and_error_never_above_warn() -> None:
    boxes = {m: BoxStats.of(np.array([0.938, 0.9977, 1.0, 1.0])) for m in ("dice", "ios", "iom")}
    assert boxes["ios"].lower_whisker > boxes["ios"].q1  # four points, one an outlier
    error, warn = threshold_sets(boxes)
    assert warn.dice == round(boxes["dice"].q1, 3) and error.dice == warn.dice


def test_frames_above_the_median_are_kept() -> None:
    kept, cut = kept_frames(np.array([0.5, 0.9, np.nan, 0.7, 0.95]))
    assert cut == pytest.approx(0.8) and kept.tolist() == [False, True, False, False, True]
    kept, cut = kept_frames(np.array([0.5, 0.9]), min_dice=0.4)
    assert cut == 0.4 and kept.all()
    # Most frames tie at the best fit: none is above the median, the frames at it are kept.
    kept, cut = kept_frames(np.array([1.0, 0.98, 1.0, 1.0, np.nan]))
    assert cut == 1.0 and kept.tolist() == [True, False, True, True, False]
    kept, _ = kept_frames(np.array([1.0, 1.0]), min_dice=1.0)
    assert not kept.any()  # a cut the user gave is kept to


T = ThresholdSet("error", "lower whisker", 0.95, 0.99, 0.99)


@pytest.mark.parametrize(
    "dice, ios, iom, expected",
    [
        (0.99, 0.99, 0.99, "none"),  # not below the dice threshold
        (math.nan, 0.5, 0.5, "none"),  # undefined: no evidence
        (0.87, 0.787, 0.999, "fp"),
        (0.83, 0.984, 0.716, "fn"),  # a little IoS lost with the false-negative patch does not name fp
        (0.80, 0.80, 0.80, "fp+fn"),
        (0.94, 0.985, 0.984, "fp+fn"),  # both a little low
        (0.94, 0.995, 0.992, "fn"),  # neither below its own: the smaller margin (in proportion) names it
        (0.0, math.nan, 0.0, "fn"),  # no road in the prediction at all
    ],
)
def test_error_types(dice: float, ios: float, iom: float, expected: str) -> None:
    assert error_types(np.array([dice]), np.array([ios]), np.array([iom]), T)[0] == expected


def test_reported_below_counts_frames_strictly_below_each_threshold() -> None:
    counts = reported_below(np.array([0.5, 0.8, 0.8, np.nan, 0.9]), np.array([0.0, 0.8, 0.81, 1.0]))
    assert counts.tolist() == [0, 1, 3, 4]
    assert ratio(np.array([1, 0]), np.array([2, 0])).tolist()[0] == 0.5 and math.isnan(ratio(0, 0))


def test_a_record_keeps_not_measured_apart_from_undefined_through_its_json_line() -> None:
    dropped = FrameRecord("a", "val", "town", "ground", note="12 ground-truth pixels labelled ground")
    studied = FrameRecord("b", "val", "town", "no", map=0, dice_gt=math.nan, ident_fp_cells=3, roads=[])
    assert dropped.to_json() == {
        "frame": "a",
        "split": "val",
        "city": "town",
        "dropped": "ground",
        "note": "12 ground-truth pixels labelled ground",
    }
    line = json.loads(json.dumps(studied.to_json(), allow_nan=False))
    assert line["dice_gt"] is None and "dice_pred" not in line and line["roads"] == []
    back = FrameRecord.from_json(line)
    assert math.isnan(back.number("dice_gt")) and back.dice_gt is not None and back.dice_pred is None
    assert back.ident_fp_cells == 3 and back.map == 0 and FrameRecord.from_json(dropped.to_json()) == dropped


def test_a_studys_key_holds_its_maps_bytes_not_their_path(tmp_path: Path) -> None:
    """A map edited in place gives other records (a resume must refuse, or judge a fold again); one copied does not."""
    first, copy = tmp_path / "a.osm", tmp_path / "b.osm"
    first.write_text("<osm/>")
    copy.write_text("<osm/>")
    config = StudyConfig(tmp_path, tmp_path, (first,))
    key = config.key()
    assert replace(config, maps=(copy,)).key() == key
    first.write_text("<osm version='0.6'/>")
    assert config.key() != key
