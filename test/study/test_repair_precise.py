"""The map repair of a vehicle with a precise pose (``--poses`` with ``--pose-sigma``): each way is placed from its
own frames, where 5 m GPS fixes place it to metres (docs/study.md, *A vehicle with a precise pose*).

The drive is the session's erroneous one (20 frames, GPS 5 m / 4°, every way off its line by N(0, 0.8²) m), studied
at its true poses (the synth truth), once anchored at the vehicle JSON's 5 m fixes and once at the poses themselves.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from _study import EXTRACT, MAP_ERROR, Generated
from mapval_ros.cli import main
from mapval_ros.synth.world_ways import world_ways

#: The erroneous drive's seed, which is its world's (study/conftest.py).
WORLD_SEED = 5


def _true_poses(data: Generated, path: Path) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("frame", "lat", "lon", "heading_deg"))
        for name, t in sorted(data.truth.items()):
            writer.writerow((name, t["true_lat"], t["true_lon"], t["true_heading_deg"]))
    return path


@pytest.fixture(scope="module")
def studies(erroneous: Generated, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("precise")
    poses = _true_poses(erroneous, root / "poses.csv")
    out = {}
    for name, extra in (("gps", ()), ("precise", ("--pose-sigma", "0.05"))):
        out[name] = root / name
        assert main(erroneous.study_args(out[name], "--examples", "0", "--poses", str(poses), *extra)) == 0
    return out


def _offsets(report: Path) -> dict[int, float]:
    """Each changed way's offset as written (0 where only its width changed)."""
    with (report / "map_changes.csv").open(newline="") as f:
        return {int(r["way_id"]): float(r["offset_m"]) for r in csv.DictReader(f) if r["change"] != "added"}


def _rms(values: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def test_precise_poses_place_the_ways_that_gps_fixes_cannot(studies: dict[str, Path], osm_dir: Path) -> None:
    shift = world_ways(osm_dir / EXTRACT, MAP_ERROR, WORLD_SEED).shift
    precise, gps = _offsets(studies["precise"]), _offsets(studies["gps"])
    # Anchored at 5 m fixes a way seen in a frame or two is known to ~0.9 m: its line stays (or moves wrong).
    assert _rms([gps[w] - shift[w] for w in gps]) > 0.8 * _rms([shift[w] for w in gps])
    # At precise poses each way's offset is its frames' own: within a few centimetres of the world's.
    assert sum(o != 0.0 for o in precise.values()) >= 8, precise
    assert _rms([precise[w] - shift[w] for w in precise]) < 0.25 * _rms([shift[w] for w in precise])
    summary = json.loads((studies["precise"] / "summary.json").read_text())
    assert summary["repair"]["gps_sigma_m"] == 0.05 and summary["repair"]["gps_sigma_given"]
    assert "the poses' σ as given 0.05 m" in (studies["precise"] / "report.md").read_text()


def test_pose_sigma_needs_poses_and_a_positive_sigma(erroneous: Generated, tmp_path: Path) -> None:
    poses = _true_poses(erroneous, tmp_path / "poses.csv")
    for extra in (("--pose-sigma", "0.05"), ("--poses", str(poses), "--pose-sigma", "0"),
                  ("--poses", str(poses), "--pose-sigma", "nan")):  # fmt: skip
        assert main(erroneous.study_args(tmp_path / "out", *extra)) == 2
        assert not (tmp_path / "out").exists()
