"""Subscriber probe for test_replay, run as its own process: records what arrives, raw.

    python replay_probe.py OUT.json TIMEOUT TOPIC=TYPE:COUNT ...

Subscribes (reliable, keep all) to each topic with its installed message class
and ``raw=True``, so it sees the exact CDR bytes; spins until every topic has
its COUNT messages or TIMEOUT seconds pass, then writes, per topic in arrival
order, each message's header stamp (decoded with rosbags, ROS-free), the SHA-1 of
its canonical CDR (re-serialised by rosbags: the middleware pads a payload to a
multiple of 4 bytes and notes that in the encapsulation options, so the raw
bytes received can be longer than those sent), the received length and the
4-byte encapsulation header (hex).

Then it waits until its standard input closes before it leaves ROS: the test
closes it once the replayer has exited, so the two never tear down their
participants at the same time (Fast DDS can deadlock then:
mapval_ros/node/teardown.py).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the project, installed or not
from mapval_ros.node.teardown import shut_down

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def main() -> None:
    out, timeout, specs = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = rclpy.create_node("replay_probe")
    received: dict[str, list] = {}
    expected: dict[str, int] = {}
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    for spec in specs:
        topic, _, rest = spec.partition("=")
        msgtype, _, count = rest.rpartition(":")
        package, _, name = msgtype.rpartition("/")
        cls = getattr(importlib.import_module(package.replace("/", ".")), name)
        expected[topic] = int(count)
        received[topic] = []

        def callback(data: bytes, topic: str = topic, msgtype: str = msgtype) -> None:
            msg = TYPESTORE.deserialize_cdr(data, msgtype)
            stamp = msg.clock if msgtype == "rosgraph_msgs/msg/Clock" else getattr(msg, "header", None)
            stamp = getattr(stamp, "stamp", stamp)  # a header's stamp; a frame name (std_msgs/String) has none
            canonical = bytes(TYPESTORE.serialize_cdr(msg, msgtype))
            received[topic].append(
                [
                    stamp.sec * 1_000_000_000 + stamp.nanosec if stamp is not None else 0,
                    hashlib.sha1(canonical).hexdigest(),
                    len(data),
                    data[:4].hex(),
                ]
            )

        node.create_subscription(cls, topic, callback, qos, raw=True)
    print("ready", flush=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(len(received[t]) < n for t, n in expected.items()):
        rclpy.spin_once(node, timeout_sec=0.1)
    with open(out, "w") as handle:
        json.dump(received, handle)
    print(f"done: {', '.join(f'{t} {len(v)}/{expected[t]}' for t, v in received.items())}", file=sys.stderr, flush=True)
    sys.stdin.read()
    shut_down(node)


if __name__ == "__main__":
    main()
