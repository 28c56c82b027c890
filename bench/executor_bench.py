"""CPU of one executor wake with the validator's entities: rclpy's SingleThreadedExecutor against the node's own.

rclpy's executor builds each wake anew in Python from every entity of the node
(subscriptions, the parameter services, timers, the QoS event handlers), whatever
woke it; the node's (``mapval_ros/node/executor.py``) keeps its wait set and
rebuilds it only when the entities change. This bench builds a node with the
validator's five subscriptions, with and without their QoS event handlers, its
four publishers (whose default event handlers are waited on too) and a timer
that is always due, spins it, and measures thread CPU per timer callback (one
wake, one callback) after a warm-up. The node takes about four wakes per frame
(fix, heading, camera_info, segmentation), so a frame's floor is about four of
these.

    python bench/executor_bench.py [--wakes 2000] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from transport_bench import bench_env

WARM_UP = 200


def wake_us(executor_type: type, events: bool, wakes: int) -> float:
    """Thread CPU µs per wake of ``executor_type`` spinning a node like the validator (with or without its QoS
    event handlers)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.event_handler import SubscriptionEventCallbacks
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
    for kind, name in ((Image, "overlay"), (Image, "overlay_camera"), (NavSatFix, "corrected_fix")):
        node.create_publisher(kind, f"~/{name}", 2)  # their QoS event handlers are waited on too
    node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    executor = executor_type()
    calls, cpu = [0], [0.0]

    def on_timer() -> None:
        calls[0] += 1
        if calls[0] == WARM_UP:
            cpu[0] = time.thread_time()
        elif calls[0] == WARM_UP + wakes:
            cpu[0] = time.thread_time() - cpu[0]
            executor.shutdown(timeout_sec=0)

    node.create_timer(0.0005, on_timer)
    executor.add_node(node)
    executor.spin()
    node.destroy_node()
    return 1e6 * cpu[0] / wakes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wakes", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mapval_ros.node.executor import KeptWaitSetExecutor

    os.environ.update(bench_env())  # this process is the node
    rclpy.init()
    try:
        for _ in range(args.rounds):
            for executor_type in (SingleThreadedExecutor, KeptWaitSetExecutor):
                plain, events = wake_us(executor_type, False, args.wakes), wake_us(executor_type, True, args.wakes)
                print(
                    f"{executor_type.__name__}: CPU per wake {plain:.0f} µs without QoS event handlers, "
                    f"{events:.0f} µs with them (load {os.getloadavg()[0]:.1f})"
                )
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
