"""The node's map tile follows the vehicle across the map: each cell's cut in the background before the vehicle
comes to it, so no frame on the drive waits for a tile."""

from __future__ import annotations

import math

from _node_probe import VALIDATION, Stamps, TownFrames, node_and_probe, status_of, values
from mapval_ros.geo import GeoPose, LocalFrame

next_stamp = Stamps()


def test_tile_is_replaced_while_driving_across_the_map(tmp_path) -> None:
    town_frames = TownFrames(tmp_path, count=1)
    # The tiles of the 100 m cells ahead are cut 30 m before the vehicle comes to them (the view reaches 44 m).
    # The route crosses blocks, up to 49 m from the nearest road: judged at the widest coverage radius, every
    # frame says which tile it was validated on.
    with node_and_probe(
        town_frames.map_file,
        "tile_radius_m:=120.0",
        "tile_prefetch_m:=30.0",
        "coverage_radius_m:=50.0",
        log=tmp_path / "node.log",
        name="probe_drive",
    ) as probe:
        lat0, lon0 = town_frames.center
        frame = LocalFrame(lat0, lon0)
        route = []
        for step in range(81):  # 400 m west to east through the town centre, 5 m per frame
            lat, lon = frame.to_geodetic(-200.0 + 5.0 * step, 0.0)
            route.append(GeoPose(float(lat), float(lon), 0.0))
        probe.send_until_validated(next_stamp, town_frames.labels[0], route[0])
        centres, loads, messages = [], [], []
        for pose in route[1:]:
            status = status_of(probe.send_frame(next_stamp(), town_frames.labels[0], pose), VALIDATION)
            got = values(status)
            messages.append(status.message)
            if "ios" in got:
                centres.append(got["tile_center"])
                loads.append(int(got["tile_loads"]))
        assert len(centres) == len(route) - 1, [m for m in messages if "tile" in m]
        distinct = list(dict.fromkeys(centres))
        assert len(distinct) >= 4, distinct
        assert loads == sorted(loads) and loads[-1] >= len(distinct)
        # every frame on its cell's tile: its centre within half a cell's diagonal of the vehicle
        for centre, pose in zip(centres, route[1:], strict=True):
            lat, lon = (float(v) for v in centre.split(","))
            x, y = LocalFrame(lat, lon).to_local(pose.lat, pose.lon)
            assert math.hypot(float(x), float(y)) <= 50.0 * math.sqrt(2.0) + 1e-6
