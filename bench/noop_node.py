"""A node that does nothing but answer each segmentation frame: the floor the validator's latency is measured against.

It subscribes to the same four inputs with the same QoS and the same malloc
thresholds as the validator (so it pays the same receiving), keeps nothing, and
answers each frame with a DiagnosticArray stamped like it, from the subscription
callback. What the validator's latency has
above this node's is the validator's own work.

    python bench/noop_node.py --ros-args -r segmentation:=/bench/noop/segmentation ... [-p qos.reliability:=best_effort]
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NAME = "mapval_noop"
ANSWER = f"{NAME}: answer"


def main() -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix

    from mapval_ros.memory import NODE_TRIM_THRESHOLD_BYTES, keep_freed_buffers
    from mapval_ros.node.teardown import spin
    from mapval_ros.node.transport import use_shipped_profile
    from mapval_ros.runtime.settings import defaults

    use_shipped_profile()  # as the validator does
    keep_freed_buffers(NODE_TRIM_THRESHOLD_BYTES)
    rclpy.init(args=sys.argv)
    node = rclpy.create_node(NAME)
    node.declare_parameter("qos.reliability", defaults()["qos.reliability"])
    reliable = node.get_parameter("qos.reliability").value == "reliable"
    qos = QoSProfile(
        depth=int(defaults()["qos.depth"]),
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
    )
    publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)

    def answer(msg: Image) -> None:
        array = DiagnosticArray()
        array.header.stamp = msg.header.stamp
        array.status = [
            DiagnosticStatus(
                level=DiagnosticStatus.OK, name=ANSWER, message="received", hardware_id=msg.header.frame_id
            )
        ]
        publisher.publish(array)

    node.create_subscription(Image, "segmentation", answer, qos)
    for kind, topic in ((CameraInfo, "camera_info"), (NavSatFix, "fix"), (Imu, "heading")):
        node.create_subscription(kind, topic, lambda msg: None, qos)
    spin(node)
    return 0


if __name__ == "__main__":
    sys.exit(main())
