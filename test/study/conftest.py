"""Generated datasets for the study tests, made once per session on a real OSM extract.

``clean``: frames drawn from their own map (GPS noise 3 m / 2°), two of them with
``ground`` painted into the ground truth (data cleaning must drop them).
``erroneous``: a drive over a world that differs from its map as real OSM does
(:func:`_study.erroneous_drive`).
Both carry injected false-positive and false-negative predictions.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from _study import EXTRACT, GROUND_FRAMES, SCHEDULE, SIZE, Generated, erroneous_drive
from mapval_ros.cli import main
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.truth import read_truth


def _paint_ground(root: Path, index: int) -> None:
    path = next((root / "gtFine" / "val").rglob(f"*_{index:06d}_000019_gtFine_labelIds.png"))
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    labels[-30:-20, 100:140] = 6
    assert cv2.imwrite(str(path), labels)


@pytest.fixture(scope="session")
def clean(tmp_path_factory, osm_dir: Path) -> Generated:
    root = tmp_path_factory.mktemp("study_clean")
    synthesize(
        root, osm_dir / EXTRACT, frames=26, seed=4, gps_noise_m=3.0, heading_noise_deg=2.0, size=SIZE, errors=SCHEDULE
    )
    for index in GROUND_FRAMES:
        _paint_ground(root, index)
    return Generated(root, osm_dir / EXTRACT, read_truth(root))


@pytest.fixture(scope="session")
def erroneous(tmp_path_factory, osm_dir: Path) -> Generated:
    return erroneous_drive(tmp_path_factory.mktemp("study_error"), osm_dir, frames=20, seed=5)


@pytest.fixture(scope="session")
def clean_report(clean: Generated, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("clean_report") / "report"
    assert main(clean.study_args(out)) == 0
    return out


@pytest.fixture(scope="session")
def erroneous_report(erroneous: Generated, tmp_path_factory) -> Path:
    """The study of the map as given (``--no-repair``): what map error does to it; the repair is test_repair.py's."""
    out = tmp_path_factory.mktemp("error_report") / "report"
    assert main(erroneous.study_args(out, "--no-repair")) == 0
    return out
