"""CPU of one wake of rclpy's SingleThreadedExecutor with the validator's entities: the node's floor per message.

Each message that wakes the executor costs a wait set built anew in Python from
every entity of the node (subscriptions, the parameter services, timers, the QoS
event handlers), whatever the message. This bench builds a node with the
validator's five subscriptions, with and without their QoS event handlers, and a
timer that is always due, and measures thread CPU per ``spin_once`` (one wake,
one callback). The node takes about four wakes per frame (fix, heading,
camera_info, segmentation), so a frame's floor is about four of these.

    python bench/executor_bench.py [--wakes 2000] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import time


def wake_us(events: bool, wakes: int) -> float:
    """Thread CPU µs per executor wake of a node like the validator (with or without its QoS event handlers)."""
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix
    from std_msgs.msg import String

    node = rclpy.create_node(f"mapval_executor_bench_{int(events)}")
    for kind, name in ((NavSatFix, "fix"), (Imu, "heading"), (CameraInfo, "camera_info"), (Image, "segmentation")):
        callbacks = SubscriptionEventCallbacks(incompatible_qos=lambda _: None, message_lost=lambda _: None)
        node.create_subscription(
            kind, f"~/{name}", lambda _: None, QoSProfile(depth=5), event_callbacks=callbacks if events else None
        )
    node.create_subscription(String, "~/frame_name", lambda _: None, QoSProfile(depth=5))
    node.create_timer(0.0005, lambda: None)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    for _ in range(200):  # warm-up
        executor.spin_once()
    start = time.thread_time()
    for _ in range(wakes):
        executor.spin_once()
    cpu = time.thread_time() - start
    executor.shutdown()
    node.destroy_node()
    return 1e6 * cpu / wakes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wakes", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    import rclpy

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    try:
        for _ in range(args.rounds):
            plain, events = wake_us(False, args.wakes), wake_us(True, args.wakes)
            print(
                f"CPU per wake: {plain:.0f} µs without QoS event handlers, {events:.0f} µs with them "
                f"(load {os.getloadavg()[0]:.1f})"
            )
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
