"""The node draws overlays only while someone subscribes, and names roads only on frames that call for it.

An overlay is a 2048×1024 drawing that nobody reads unless subscribed (image_transport's publishers
work the same way); the roads the errors are on are said by an alarm message (a metric below its
warn threshold) and by the BEV overlay. Node and probe in two processes; the probe subscribes to
no overlay until the last step.
"""

from __future__ import annotations

import threading

from sensor_msgs.msg import Image

from _node_probe import VALIDATION, Stamps, TownFrames, node_and_probe, status_of, values
from _side_street import street_frame
from mapval_ros.runtime.settings import NODE_NAME
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON

next_stamp = Stamps()
SIZE = (512, 256)


def test_no_overlay_drawn_without_a_subscriber_and_roads_named_on_demand(tmp_path, town_frames: TownFrames) -> None:
    town = town_frames  # 512×256, the size of the street frame below
    with node_and_probe(
        town.map_file, "overlay_max_hz:=0.0", log=tmp_path / "node.log", name="probe_on_demand", overlays=False
    ) as probe:
        _, array = probe.send_until_validated(next_stamp, town.labels[0], town.poses[0])
        got = values(status_of(array, VALIDATION))
        assert float(got["dice"]) > 0.9  # a good frame: no metric below its warn threshold (0.85)
        assert got["overlays_drawn"] == "0"
        assert not any(key.startswith("worst_") for key in got), got

        tile = town.source.tile(TOWN_LAT, TOWN_LON, 400.0)
        bad = street_frame(tile, "Sackgasse", "fn", size=SIZE, patch_m=(12.0, 3.0))  # IoM 0.80
        _, array = probe.send_until_validated(next_stamp, bad.labels, bad.pose)
        got = values(status_of(array, VALIDATION))
        assert float(got["iom"]) < 0.85 and got["worst_fn_name"] == "Sackgasse"
        assert got["overlays_drawn"] == "0"

        arrived = threading.Event()
        probe.node.create_subscription(Image, f"/{NODE_NAME}/overlay", lambda msg: arrived.set(), 2)
        for _ in range(40):  # until the node has matched the new subscriber and drawn for it
            _, array = probe.send_until_validated(next_stamp, town.labels[0], town.poses[0])
            if arrived.wait(timeout=1.0):
                break
        assert arrived.is_set(), "no overlay once subscribed"
        _, array = probe.send_until_validated(next_stamp, town.labels[0], town.poses[0])
        got = values(status_of(array, VALIDATION))
        assert int(got["overlays_drawn"]) >= 2  # the camera overlay is still unsubscribed: BEV ones only
        assert "worst_fn_name" in got  # the BEV overlay labels the roads, so they are named
