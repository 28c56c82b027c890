"""``mapval study`` on frames whose world differs from their map as real OSM does: what the thresholds become,
what they report, and the curves."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from _study import Generated


def _summary(report: Path) -> dict:
    return json.loads((report / "summary.json").read_text())


def test_map_error_lowers_the_thresholds_below_the_clean_maps(erroneous_report: Path, clean_report: Path) -> None:
    error, clean = _summary(erroneous_report), _summary(clean_report)
    # The study's 1 m map-edge tolerance leaves out most of the map's offset and width strips; what is left of the
    # map error still lowers the ground truth's fit (by about 0.01; 0.05 on the paper's metrics).
    assert error["dice_after"]["mean"] < clean["dice_after"]["mean"] - 0.005
    for level in ("warn", "error"):
        assert error["thresholds"][level]["dice"] < clean["thresholds"][level]["dice"]


def test_injected_errors_are_mostly_reported_with_their_type(erroneous_report: Path, erroneous: Generated) -> None:
    """At the error (lower-whisker) thresholds on the kept frames; map error costs some of the typing and some
    reports, as on real data (the rates are in docs/study.md)."""
    with (erroneous_report / "frames.csv").open(newline="") as f:
        table = {r["frame"]: r for r in csv.DictReader(f) if r["kept"] == "1"}
    fp, fn = erroneous.injected("fp") & set(table), erroneous.injected("fn") & set(table)
    assert len(fp) >= 2 and len(fn) >= 2
    found_fp = sum(table[n]["reported"] in ("fp", "fp+fn") for n in fp)
    found_fn = sum(table[n]["reported"] in ("fn", "fp+fn") for n in fn)
    assert found_fp + found_fn >= 0.7 * (len(fp) + len(fn)), (found_fp, len(fp), found_fn, len(fn))
    rates = _summary(erroneous_report)["rates"]
    assert rates["warn"]["kept"]["reported"] >= rates["error"]["kept"]["reported"]


def test_curves_are_monotone_where_they_must_be(erroneous_report: Path) -> None:
    curves = _summary(erroneous_report)["curves"]
    t = np.array(curves["thresholds"])
    assert np.all(np.diff(t) > 0)
    for name, values in curves["relative_count"].items():
        v = np.array(values, dtype=float)
        assert np.all(np.diff(v) >= 0), name  # more frames fall below a higher threshold
        assert v[0] == 0.0 and 0.0 <= v[-1] <= 1.0
    total = np.array(curves["relative_count"]["all"])
    typed = sum(np.array(curves["relative_count"][k]) for k in ("fp", "fn", "fp+fn"))
    assert np.allclose(total, typed)  # every reported frame has one type
    for series in (curves["precision"], curves["recall"]):
        for values in series.values():
            v = np.array([np.nan if x is None else x for x in values], dtype=float)
            assert np.all((v[np.isfinite(v)] >= 0) & (v[np.isfinite(v)] <= 1))


def test_rates_add_up_and_the_report_says_them(erroneous_report: Path) -> None:
    summary = _summary(erroneous_report)
    text = (erroneous_report / "report.md").read_text()
    for level in ("error", "warn"):
        for population in ("kept", "studied"):
            r = summary["rates"][level][population]
            assert r["reported"] == sum(r["by_type"].values())
            assert r["with_true_error_reported"] + r["agreeing_reported"] == r["reported"]
            assert r["with_true_error"] + r["agreeing"] == r["frames"]
        r = summary["rates"][level]["kept"]
        assert f"| {r['reported']} of {r['frames']} (" in text
