"""The study's inputs: poses from a file instead of the correction, several maps, bad options."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from _study import Generated
from mapval_ros.cli import main


def _table(report: Path) -> dict[str, dict[str, str]]:
    with (report / "frames.csv").open(newline="") as f:
        return {r["frame"]: r for r in csv.DictReader(f)}


def test_poses_from_mapval_localize_give_the_corrections_numbers(
    clean: Generated, clean_report: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    poses = tmp_path / "poses.csv"
    assert (
        main(
            [
                "localize",
                "--dataset",
                str(clean.root),
                "--split",
                "val",
                "--map",
                str(clean.map_file),
                "--out",
                str(poses),
            ]
        )
        == 0
    )
    out = tmp_path / "report"
    assert main(clean.study_args(out, "--poses", str(poses), "--examples", "0")) == 0
    corrected, given = _table(clean_report), _table(out)
    assert set(corrected) == set(given)
    for name, row in given.items():
        assert row["dropped"] == corrected[name]["dropped"]
        if row["dropped"] == "no":
            assert row["corrected"] == "1"
            for metric in ("dice_gt", "dice_pred", "ios_pred", "iom_pred"):
                assert float(row[metric]) == pytest.approx(float(corrected[name][metric]), abs=0.01), (name, metric)
            assert 0.0 <= float(row["dice_before"]) < float(row["dice_gt"]) + 1e-9  # at the vehicle JSON's pose
    # Corrected on the map, they are no precise poses to anchor its repair at: --pose-sigma is refused, saying why.
    assert main(clean.study_args(tmp_path / "precise", "--poses", str(poses), "--pose-sigma", "0.05")) == 2
    assert "corrected on the map" in capsys.readouterr().err and not (tmp_path / "precise").exists()


def test_each_frame_uses_the_first_map_that_covers_it(clean: Generated, osm_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    elsewhere = osm_dir / "hamburg-hafen.osm.pbf"
    assert main(clean.study_args(out, "--map", str(elsewhere), "--examples", "0")) == 0  # after the right one
    assert {r["map"] for r in _table(out).values() if r["dropped"] == "no"} == {"0"}
    out2 = tmp_path / "report2"
    args = clean.study_args(out2, "--examples", "0")
    at = args.index("--map")
    args[at + 1 : at + 2] = [str(elsewhere), "--map", str(clean.map_file)]
    assert main(args) == 0
    table = _table(out2)
    assert {r["map"] for r in table.values() if r["dropped"] == "no"} == {"1"}
    # Both studies have two maps, so neither repairs one (that takes one map): the same map gives the same numbers.
    assert [r["dice_pred"] for r in table.values()] == [r["dice_pred"] for r in _table(out).values()]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--workers", "0"], "--workers must be at least 1"),
        (["--scheduler", "tcp://127.0.0.1:1"], "needs the dask executor"),
        (["--min-dice", "1.5"], "--min-dice must be in [0, 1)"),
        (["--city", "atlantis"], "city atlantis in none of the splits"),
        (["--search-radius", "80"], "--search-radius must be in (0, 50] m"),
        (["--false-alarm-rate", "1.5"], "--false-alarm-rate must be in (0, 1)"),
        (["--thresholds", "/nonexistent/thresholds.yaml"], "cannot read thresholds /nonexistent/thresholds.yaml"),
    ],
)
def test_a_users_mistake_is_one_line_and_exit_2(
    clean: Generated, tmp_path: Path, capsys, extra: list[str], message: str
) -> None:
    assert main(clean.study_args(tmp_path / "report", *extra)) == 2
    assert not (tmp_path / "report").exists()  # nothing written for a mistake
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mapval study: error:") and message in err[0], err
