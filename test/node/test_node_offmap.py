"""A frame whose fix has no map road within coverage_radius_m is not judged: a WARN with the reason, no alarm.

In the middle of a block of the synthetic town the nearest mapped centreline is 20-35 m away, inside the tile: a
segmentation showing road there (a road the map lacks) would be IoS 0, an fp alarm at once with raise_k 1. The
node says the frame is not judged and raises nothing; frames on the road are validated as ever; with the radius
widened past that distance at run time the same frame is judged (and alarmed on).
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from _node_probe import FAR_STEP_S, VALIDATION, Stamps, TownFrames, node_and_probe, status_of, values
from mapval_ros.geo import GeoPose
from mapval_ros.validation.labels import NAME_TO_ID

ROAD = NAME_TO_ID["road"]
stamps = Stamps(FAR_STEP_S)


def _inside_a_block(town: TownFrames) -> tuple[GeoPose, float]:
    """A pose 20-35 m from the nearest mapped centreline, the nearest such to the town's centre; that distance."""
    tile = town.source.tile(*town.center, 800.0)
    grid = np.arange(-300.0, 301.0, 10.0)
    points = [(x, y, float(tile.segments.distance_to(x, y).min())) for x in grid for y in grid]
    x, y, distance = min((p for p in points if 20.0 < p[2] < 35.0), key=lambda p: abs(p[0]) + abs(p[1]))
    lat, lon = tile.frame.to_geodetic(x, y)
    return GeoPose(float(lat), float(lon), 0.0), distance


def test_a_frame_far_from_every_mapped_road_is_not_judged_and_raises_no_alarm(tmp_path, town_frames: TownFrames):
    pose, distance = _inside_a_block(town_frames)
    all_road = np.full((256, 512), ROAD, dtype=np.uint8)
    debounce = ("alarms.raise_k:=1", "alarms.window_n:=1", "alarms.clear_m:=1")
    with node_and_probe(town_frames.map_file, *debounce, log=tmp_path / "node.log", name="probe_offmap") as probe:
        for _ in range(40):  # until camera_info and the pose have come (topics are not ordered)
            status = status_of(probe.send_frame(stamps(), all_road, pose), VALIDATION)
            if not status.message.startswith(("no camera_info", "no pose")):
                break
        assert status.level == DiagnosticStatus.WARN, status.message
        assert status.message == (
            "not judged: the map has no road within 15 m of the vehicle (a road the map lacks, or a pose that far off)"
        )
        assert "ios" not in values(status) and "alarms_raised" not in values(status)
        _, array = probe.send_until_validated(stamps, town_frames.labels[0], town_frames.poses[0])
        on_road = status_of(array, VALIDATION)
        assert on_road.level == DiagnosticStatus.OK, on_road.message
        assert values(on_road)["alarms_raised"] == "0"
        assert probe.set_parameter("coverage_radius_m", distance + 5.0).successful
        judged = status_of(probe.send_frame(stamps(), all_road, pose), VALIDATION)
        assert judged.level == DiagnosticStatus.ERROR and "false-positive road" in judged.message, judged.message
        assert float(values(judged)["ios"]) < 0.5
