"""Width and lane tags, and the road configuration, against hand-worked values."""

import pytest

from mapval_ros.errors import ConfigError
from mapval_ros.map.config import RoadConfig
from mapval_ros.map.width import WidthSource, is_oneway, parse_lanes, parse_length, way_width


@pytest.fixture(scope="module")
def config() -> RoadConfig:
    return RoadConfig.default()


@pytest.mark.parametrize(
    "text, metres",
    [
        ("7", 7.0),
        ("7 m", 7.0),
        ("7.5m", 7.5),
        ("7,5", 7.5),
        (" 12 metres ", 12.0),
        ("450 cm", 4.5),
        ("24'", 24 * 0.3048),
        ("24 ft", 24 * 0.3048),
        ("12'6\"", 12 * 0.3048 + 6 * 0.0254),
        (".5", 0.5),
    ],
)
def test_parse_length_accepts_metric_and_imperial(text, metres):
    assert parse_length(text) == pytest.approx(metres, abs=1e-12)


@pytest.mark.parametrize("text", ["narrow", "", "3-4", "5;6", "7 m wide", "m", "-3", "7..5", None, "1e3"])
def test_parse_length_rejects_junk(text):
    assert parse_length(text) is None


def test_parse_lanes(config):
    assert parse_lanes("2", config.max_lanes) == 2
    for junk in ("0", "2;3", "many", "40", "1.5", None):
        assert parse_lanes(junk, config.max_lanes) is None


def test_width_tag_wins_and_junk_falls_back(config):
    assert way_width({"width": "7"}, "residential", config) == (7.0, WidthSource.TAG, False, False)
    assert way_width({"width": "7,5", "lanes": "4"}, "primary", config) == (7.5, WidthSource.TAG, False, False)
    assert way_width({"width:carriageway": "6.5", "width": "12"}, "secondary", config)[0] == 6.5
    assert way_width({"width": "narrow"}, "residential", config) == (4.5, WidthSource.DEFAULT, True, False)
    assert way_width({"width:lanes": "3|x"}, "residential", config) == (4.5, WidthSource.DEFAULT, True, False)


@pytest.mark.parametrize(
    "tags",
    [
        {"lanes": "many"},
        {"lanes": "40"},
        {"lanes": "2;3"},
        {"lanes:forward": "x"},
        {"lanes:forward": "8", "lanes:backward": "8"},
    ],
)
def test_junk_lanes_fall_back_to_the_class_default_and_say_so(config, tags):
    assert way_width(tags, "residential", config) == (4.5, WidthSource.DEFAULT, False, True)


def test_junk_lanes_beside_a_usable_lane_count_are_still_reported(config):
    width, source, _, lanes_rejected = way_width(
        {"lanes": "x", "lanes:forward": "1", "lanes:backward": "1"}, "residential", config
    )
    assert (source, lanes_rejected) == (WidthSource.LANES, True) and width == pytest.approx(2 * config.lane_width_m)


@pytest.mark.parametrize("absurd", ["0", "200 m", "0.5", "51"])
def test_absurd_width_is_rejected(config, absurd):
    width, source, rejected, _ = way_width({"width": absurd, "lanes": "2"}, "residential", config)
    assert rejected and source is WidthSource.LANES and width == pytest.approx(2 * config.lane_width_m)


def test_lanes_times_lane_width(config):
    lane = config.lane_width_m
    assert way_width({"lanes": "3"}, "motorway", config)[:2] == (pytest.approx(3 * lane), WidthSource.LANES)
    # forward + backward when lanes is missing; a missing direction of a two-way road is one lane.
    assert way_width({"lanes:forward": "2", "lanes:backward": "1"}, "primary", config)[0] == pytest.approx(3 * lane)
    assert way_width({"lanes:forward": "2"}, "primary", config)[0] == pytest.approx(3 * lane)
    assert way_width({"lanes:forward": "2", "oneway": "yes"}, "primary", config)[0] == pytest.approx(2 * lane)
    assert way_width({"width:lanes": "3|3.5"}, "primary", config)[:2] == (6.5, WidthSource.LANE_WIDTHS)


def test_class_default_is_oneway_aware(config):
    assert way_width({}, "residential", config)[:2] == (4.5, WidthSource.DEFAULT)
    assert way_width({"oneway": "yes"}, "residential", config)[0] == 3.0
    assert way_width({"oneway": "-1"}, "residential", config)[0] == 3.0
    assert way_width({"junction": "roundabout"}, "primary", config)[0] == 3.1
    assert way_width({}, "motorway", config)[0] == 6.5  # motorway implies oneway
    assert way_width({"oneway": "no"}, "motorway", config)[0] == 13.0
    assert is_oneway({"oneway": "no", "junction": "roundabout"}, "residential", config) is False


def test_every_road_class_has_a_plausible_default(config):
    lo, hi = config.width_range_m
    assert set(config.default_width_m) == set(config.road_classes)
    for two_way, one_way in config.default_width_m.values():
        assert lo <= one_way < two_way <= hi


def test_config_errors_are_typed(config, tmp_path):
    data = dict(config.__dict__.items())
    broken = dict(data, default_width_m={k: v for k, v in data["default_width_m"].items() if k != "service"})
    with pytest.raises(ConfigError, match="service"):
        RoadConfig.from_dict(broken)
    with pytest.raises(ConfigError, match="width_range_m"):
        RoadConfig.from_dict(dict(data, width_range_m=[5.0, 1.0]))
    bad = tmp_path / "roads.yaml"
    bad.write_text("road_classes: [residential\n")
    with pytest.raises(ConfigError):
        RoadConfig.load(bad)
