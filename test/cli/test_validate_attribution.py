"""``mapval validate --attribution``: the map roads each frame's errors are on, beside the metrics CSV."""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import pytest

from mapval_ros.cli import main
from mapval_ros.cli.validate_cmd import ATTRIBUTION_COLUMNS
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.town import town_layout
from mapval_ros.synth.truth import read_truth

STREETS = {tags["name"] for _, tags in town_layout(1)[1] if "name" in tags}


@pytest.fixture(scope="module")
def town_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("town")
    synthesize(root, frames=4, seed=1, size=(1024, 512), errors="fp,fn,none,fn:16x5")
    return root


def _run(capsys, town_root: Path, *args: str) -> tuple[int, str]:
    code = main(
        [
            "validate",
            "--dataset",
            str(town_root),
            "--split",
            "val",
            "--map",
            str(town_root / "town.osm"),
            "--predictions",
            str(town_root / "predictions"),
            *args,
        ]
    )
    return code, capsys.readouterr().err


def test_every_error_square_metre_is_on_a_named_street_or_off_map(town_root: Path, tmp_path: Path, capsys) -> None:
    metrics_csv, roads_csv = tmp_path / "m.csv", tmp_path / "roads.csv"
    assert _run(capsys, town_root, "--out", str(metrics_csv), "--attribution", str(roads_csv))[0] == 0
    with roads_csv.open(newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == ATTRIBUTION_COLUMNS
        roads = defaultdict(list)
        for row in reader:
            roads[row["frame"]].append(row)
    with metrics_csv.open(newline="") as f:
        metrics = {row["frame"]: row for row in csv.DictReader(f)}
    truth = read_truth(town_root)
    assert set(roads) <= set(metrics) == set(truth)
    for name, record in truth.items():
        rows = roads[name]
        for kind in ("fp", "fn"):  # the rows split the frame's FP and FN area without losing any
            assert sum(float(r[f"{kind}_m2"]) for r in rows) == pytest.approx(
                float(metrics[name][f"{kind}_area_m2"]), abs=1e-3 * (len(rows) + 1)
            )
        for r in rows:
            if r["way_id"]:
                assert int(r["way_id"]) > 0 and r["highway"] in ("residential", "secondary", "tertiary", "service")
                assert r["name"] in STREETS | {""}
            else:
                assert (r["name"], r["highway"], r["fn_m2"]) == ("off-map", "", "0.000")
        if not record["errors"]:
            continue
        (error,) = record["errors"]
        kind = error["kind"]
        top = max(rows, key=lambda r: float(r[f"{kind}_m2"]))
        # The injected patch lies on (fn) or just beside (fp) the street the vehicle drives on: one way gets it.
        assert top["way_id"] and top["name"] in STREETS
        assert float(top[f"{kind}_m2"]) >= 0.8 * error["area_m2"]


def test_the_attribution_csv_is_written_whole_or_not_at_all(town_root: Path, tmp_path: Path, capsys) -> None:
    metrics_csv = tmp_path / "m.csv"
    code, err = _run(capsys, town_root, "--out", str(metrics_csv), "--attribution", str(tmp_path / "no" / "roads.csv"))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "does not exist" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # neither output, nor a temporary file, is left
