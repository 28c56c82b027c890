"""Property tests (Hypothesis): mutated maps and frames end in exit 0 or 2, at most two stderr lines, never a traceback.

The mutants come from real files (a real OSM extract as PBF, XML and gzip XML;
a generated Cityscapes frame's camera and vehicle JSON and label PNG) through
``_mutants``; a mutant certain to be corrupt must never give numbers. Examples
are bounded and derandomized, so a run is fast and the same every time.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import random
import shutil
import tempfile
from pathlib import Path

import osmium
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _mutants import mutate_gzip_xml, mutate_json, mutate_label_png, mutate_osm_xml, mutate_pbf
from mapval_ros.cli import main
from mapval_ros.dataset import CityscapesDataset
from mapval_ros.synth.generate import synthesize

PROPERTY = settings(
    max_examples=25,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
EXTRACT = "darmstadt-komponistenviertel.osm.pbf"


class Files(dict):
    """Seed files by name; a short repr, since Hypothesis prints the arguments of a failing example."""

    def __repr__(self) -> str:
        return f"Files({sorted(self)})"


def _run(capsys, argv: list[str]) -> tuple[int, str]:
    """Run the CLI in this process: any exception but the CLI's own handling fails the test with its traceback."""
    code = main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code in (0, 2), (code, err)
    assert len(lines) <= 2, err
    assert "Traceback" not in err
    return code, out


def _check_map_info(capsys, path: Path) -> None:
    code, out = _run(capsys, ["map", "info", "--json", str(path)])
    if code == 0:
        info = json.loads(out)
        min_lon, min_lat, max_lon, max_lat = info["bbox"]
        assert -180 <= min_lon <= max_lon <= 180 and -90 <= min_lat <= max_lat <= 90
        assert info["road_ways"] >= 1 and math.isfinite(info["length_km"]) and math.isfinite(info["area_km2"])


@pytest.fixture(scope="module")
def osm_files(osm_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("osm")
    xml = folder / "extract.osm"
    with osmium.SimpleWriter(str(xml)) as writer:
        for obj in osmium.FileProcessor(str(osm_dir / EXTRACT)):
            writer.add(obj)
    return Files(
        pbf=(osm_dir / EXTRACT).read_bytes(), xml=xml.read_bytes(), gz=gzip.compress(xml.read_bytes(), mtime=0)
    )


#: Map file suffix → how a mutant of it is made from the seed files.
MAP_MUTANTS = {
    ".osm": lambda files, rng: mutate_osm_xml(files["xml"], rng)[0],
    ".osm.pbf": lambda files, rng: mutate_pbf(files["pbf"], rng)[0],
    ".osm.gz": lambda files, rng: mutate_gzip_xml(files["gz"], rng)[0],
}


@pytest.mark.parametrize("suffix", MAP_MUTANTS)
@PROPERTY
@given(rng=st.randoms(use_true_random=False))
def test_mutated_map(osm_files, tmp_path, capsys, suffix: str, rng: random.Random):
    path = tmp_path / f"mutant{suffix}"
    path.write_bytes(MAP_MUTANTS[suffix](osm_files, rng))
    _check_map_info(capsys, path)


@pytest.fixture(scope="module")
def frame_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("frame")
    synthesize(root, frames=1, seed=9, size=(512, 256))
    (frame,) = CityscapesDataset(root).frames("val")
    return root, frame


#: Which file of the frame each test mutates, and how.
MUTATORS = {
    "camera": lambda data, rng: mutate_json(data, rng, optional=("baseline",)),
    "vehicle": mutate_json,
    "label_ids": mutate_label_png,
}


def _validate_mutant(frame_dataset, capsys, which: str, rng: random.Random) -> None:
    root, frame = frame_dataset
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "data"
        shutil.copytree(root, copy)
        target = copy / getattr(frame, which).relative_to(root)
        mutant, corrupt = MUTATORS[which](target.read_bytes(), rng)
        target.write_bytes(mutant)
        out = Path(tmp) / "metrics.csv"
        code, _ = _run(
            capsys,
            ["validate", "--dataset", str(copy), "--split", "val", "--map", str(copy / "town.osm"), "--out", str(out)],
        )
        if corrupt:
            assert code == 2 and not out.exists(), "a certainly corrupt frame gave numbers"
        if code == 0:
            with out.open(newline="") as f:
                (row,) = list(csv.DictReader(f))
            assert 0.0 <= float(row["heading_deg"]) < 360.0
            assert row["dice"] == "nan" and row["note"] or 0.0 <= float(row["dice"]) <= 1.0
        else:
            assert not out.exists()


@pytest.mark.parametrize("which", MUTATORS)
@PROPERTY
@given(rng=st.randoms(use_true_random=False))
def test_mutated_frame_file(frame_dataset, capsys, which: str, rng: random.Random):
    _validate_mutant(frame_dataset, capsys, which, rng)
