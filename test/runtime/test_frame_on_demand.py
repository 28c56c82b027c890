"""FrameProcessor names the roads of a frame only when something says them, and then as validate would.

A good frame (no metric below its warn threshold, no BEV overlay) is validated plainly; a frame with a
metric below its threshold gets the roads ``validate(..., attribution=True)`` gives, asked afterwards. Its
validator follows the ``edge_tolerance`` parameter.
"""

from __future__ import annotations

import pytest

from _node_probe import TownFrames
from _side_street import street_frame
from mapval_ros.runtime.frame import FrameProcessor
from mapval_ros.runtime.pose_buffer import PoseMatch
from mapval_ros.runtime.settings import Settings, defaults
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON
from mapval_ros.validation.validator import FrameValidator

SIZE = (512, 256)


@pytest.fixture(scope="module")
def town_frames(tmp_path_factory) -> TownFrames:
    return TownFrames(tmp_path_factory.mktemp("town"), count=1, size=SIZE)


def test_roads_named_only_below_a_warn_threshold_or_with_the_bev_overlay(town_frames: TownFrames) -> None:
    town = town_frames
    processor = FrameProcessor(Settings.from_values(defaults()))
    tile = town.source.tile(TOWN_LAT, TOWN_LON, 400.0)

    good = processor.validate(town.camera, town.labels[0], tile, PoseMatch(town.poses[0], 0.0), False, False)
    assert min(good.metrics[m] for m in ("ios", "iom", "dice")) >= 0.85  # the default warn thresholds
    assert good.attribution is None and good.alarm_places() == {} and good.overlay is None

    drawn = processor.validate(town.camera, town.labels[0], tile, PoseMatch(town.poses[0], 0.0), True, False)
    assert drawn.attribution is not None and drawn.overlay is not None  # the overlay labels the roads

    bad = street_frame(tile, "Sackgasse", "fn", size=SIZE, patch_m=(12.0, 3.0))
    named = processor.validate(town.camera, bad.labels, tile, PoseMatch(bad.pose, 0.0), False, False)
    assert named.metrics["iom"] < 0.85
    expected = FrameValidator(town.camera, SIZE).validate(bad.labels, tile, bad.pose, attribution=True).attribution
    assert named.attribution is not None and named.attribution.roads == expected.roads
    assert named.attribution.worst_fn is not None and named.attribution.worst_fn.name == "Sackgasse"
    assert "iom" in named.alarm_places()


def test_the_edge_tolerance_parameter_is_the_validators(town_frames: TownFrames) -> None:
    town = town_frames
    tile = town.source.tile(TOWN_LAT, TOWN_LON, 400.0)
    bad = street_frame(tile, "Sackgasse", "fn", size=SIZE, patch_m=(12.0, 3.0))
    processor = FrameProcessor(Settings.from_values({**defaults(), "edge_tolerance": 0.6}))
    tolerant = processor.validate(town.camera, bad.labels, tile, PoseMatch(bad.pose, 0.0), False, False)
    expected = FrameValidator(town.camera, SIZE, edge_tolerance=0.6).validate(bad.labels, tile, bad.pose).metrics
    assert tolerant.metrics["iom"] == expected.iom
    processor.configure(Settings.from_values(defaults()))
    plain = processor.validate(town.camera, bad.labels, tile, PoseMatch(bad.pose, 0.0), False, False)
    assert processor.validators_built == 2 and plain.metrics["iom"] < tolerant.metrics["iom"]
