"""The rclpy layer: the validator node and its diagnostics (everything else is the ROS-free core)."""
