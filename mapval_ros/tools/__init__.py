"""Command-line ROS tools beside the node: the bag replayer and the diagnostics monitor (rclpy)."""
