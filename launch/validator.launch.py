"""Start the validator node on a ROS install.

    ros2 launch mapval_ros validator.launch.py map_file:=city.osm.pbf segmentation:=/my/seg

``map_file`` is required (a node without a map validates nothing). ``params_file``
defaults to the shipped ``config/validator.yaml``; a file of your own may hold
only the parameters it changes (the node reads its defaults from the shipped
file either way). The inputs are remapped to the topics given, each
defaulting to the node's own name for it.
"""

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

INPUTS = {
    "segmentation": "segmentation mask topic (sensor_msgs/Image)",
    "camera_info": "camera calibration topic (sensor_msgs/CameraInfo)",
    "fix": "GPS fix topic (sensor_msgs/NavSatFix)",
    "heading": "heading topic (sensor_msgs/Imu, ENU yaw)",
    "frame_name": "optional: the name of the frame that comes next (std_msgs/String, as a converted bag has it)",
}


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument("map_file", description="road map: .osm, .osm.pbf or a road index (mapval map index)"),
        DeclareLaunchArgument(
            "params_file",
            description="parameters file of the node",
            default_value=PathJoinSubstitution([FindPackageShare("mapval_ros"), "config", "validator.yaml"]),
        ),
        *(DeclareLaunchArgument(name, default_value=name, description=text) for name, text in INPUTS.items()),
    ]
    node = Node(
        package="mapval_ros",
        executable="mapval_validator",
        name="mapval_validator",
        output="screen",
        # A file name is a string whatever it looks like (YAML would read "2024" as a number).
        parameters=[
            LaunchConfiguration("params_file"),
            {"map_file": ParameterValue(LaunchConfiguration("map_file"), value_type=str)},
        ],
        remappings=[(name, LaunchConfiguration(name)) for name in INPUTS],
    )
    return LaunchDescription([*arguments, node])
