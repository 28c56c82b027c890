"""The node names the road its errors are on: status keys and alarm messages, node and probe in two processes.

Frames of the generated town on its dead-end side street (Sackgasse) with a false negative on the lane ahead,
then a false positive beside the road; one frame raises an alarm (raise_k 1 of window_n 1) and one good frame
clears it, so each frame's message is its own.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from _node_probe import VALIDATION, Probe, Stamps, node_and_probe, status_of, values
from _side_street import StreetFrame, street_frame
from mapval_ros.map import open_map
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON, write_town
from mapval_ros.validation.validator import FrameValidator

next_stamp = Stamps()
SIZE = (512, 256)


@pytest.fixture(scope="module")
def town_osm(tmp_path_factory) -> Path:
    return write_town(tmp_path_factory.mktemp("town") / "town.osm")


@pytest.fixture(scope="module")
def probe(town_osm: Path, tmp_path_factory):
    with node_and_probe(
        town_osm,
        "alarms.raise_k:=1",
        "alarms.window_n:=1",
        "alarms.clear_m:=1",
        "alarms.ios_warn:=0.97",
        "alarms.iom_warn:=0.97",
        "alarms.dice_warn:=0.5",
        "alarms.dice_error:=0.5",
        log=tmp_path_factory.mktemp("node") / "node.log",
        name="probe_attribution",
    ) as probe:
        yield probe


def _expected(town_osm: Path, frame: StreetFrame, tile_center: str):
    lat, lon = (float(v) for v in tile_center.split(","))
    tile = open_map(town_osm).tile(lat, lon, 400.0)
    return FrameValidator(frame.camera, SIZE).validate(frame.labels, tile, frame.pose, attribution=True)


@pytest.mark.parametrize("kind", ["fn", "fp"])
def test_the_worst_road_is_in_the_status_and_the_alarm_names_it(probe: Probe, town_osm: Path, kind: str) -> None:
    frame = street_frame(
        open_map(town_osm).tile(TOWN_LAT, TOWN_LON, 400.0), "Sackgasse", kind, size=SIZE, patch_m=(12.0, 3.0)
    )
    _, array = probe.send_until_validated(next_stamp, frame.labels, frame.pose)
    status = status_of(array, VALIDATION)
    got = values(status)
    expected = _expected(town_osm, frame, got["tile_center"])
    worst = expected.attribution.worst_fn if kind == "fn" else expected.attribution.worst_fp
    assert (worst.way_id, worst.name) == (frame.way_id, "Sackgasse")
    assert got[f"worst_{kind}_way"] == str(frame.way_id) and got[f"worst_{kind}_name"] == "Sackgasse"
    area = float(got[f"worst_{kind}_m2"])
    assert area == pytest.approx(getattr(worst, f"{kind}_m2"), abs=0.2)
    assert area == pytest.approx(getattr(expected.metrics, f"{kind}_area_m2"), abs=0.5)  # the patch is the error
    other = "fp" if kind == "fn" else "fn"  # a few cells along the road edges at this resolution
    other_worst = expected.attribution.worst_fp if kind == "fn" else expected.attribution.worst_fn
    other_m2 = float(got[f"worst_{other}_m2"])
    assert other_m2 == pytest.approx(getattr(other_worst, f"{other}_m2", 0.0), abs=0.2) and other_m2 < 1.0
    meaning, metric = ("false-negative road", "IoM") if kind == "fn" else ("false-positive road", "IoS")
    assert status.level == b"\x01" and status.message.startswith(f"{meaning}: {metric} ")
    assert status.message.endswith(f" < 0.97, mostly on Sackgasse (way {frame.way_id}, {area:.0f} m²)")
