"""What ``mapval_validator --help`` prints: how to start the node, its topics, its parameters (no ROS needed).

``INPUTS`` are the node's relative input names, the ones a user remaps
(``-r segmentation:=/my/seg``); the node test checks them against the
subscriptions of a running node.
"""

from __future__ import annotations

from ..runtime.settings import NODE_NAME, parameter_lines

INPUTS: dict[str, str] = {
    "segmentation": "sensor_msgs/Image      the mask: mono8/8UC1 labelIds or trainIds, or rgb8/bgr8 colours",
    "camera_info": "sensor_msgs/CameraInfo intrinsics (K) of the camera the mask comes from",
    "fix": "sensor_msgs/NavSatFix  WGS84 position of the vehicle",
    "heading": "sensor_msgs/Imu        orientation as ENU yaw (REP-103)",
    "frame_name": "std_msgs/String        optional: the name of the frame that comes next (a converted bag's)",
}
CAMERA_IMAGE = {
    "image": "sensor_msgs/Image      camera image (rgb8/bgr8) under the camera overlay "
    "(camera_image: true, image_transport: raw)",
    "image/compressed": "sensor_msgs/CompressedImage the same, PNG or JPEG as image_transport's compressed "
    "transport sends it (image_transport: compressed)",
}
OUTPUTS = {
    "~/overlay": "sensor_msgs/Image      BEV overlay, rgb8",
    "~/overlay_camera": "sensor_msgs/Image      camera-view overlay, rgb8",
    "~/corrected_fix": "sensor_msgs/NavSatFix  tracked pose (correction: self)",
    "/diagnostics": "diagnostic_msgs/DiagnosticArray  metrics, alarms, input health",
}

DESCRIPTION = (
    f"The online validator node {NODE_NAME}: segmentation masks against the street map, "
    "metrics and alarms on /diagnostics."
)


def usage_epilog() -> str:
    """Topics and parameters, as lines under the argument help."""
    lines = [
        "ROS arguments go after --ros-args: --params-file FILE, -p NAME:=VALUE, -r FROM:=TO.",
        "",
        "subscribed topics (relative names, remap with -r NAME:=TOPIC):",
    ]
    lines += [f"  {name:<18} {text}" for name, text in {**INPUTS, **CAMERA_IMAGE}.items()]
    lines += ["", "published topics:"]
    lines += [f"  {name:<18} {text}" for name, text in OUTPUTS.items()]
    lines += ["", "parameters (name, default, range or choices; defaults from config/validator.yaml):"]
    lines += parameter_lines()
    return "\n".join(lines)
