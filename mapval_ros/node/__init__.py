"""The rclpy layer: the validator node, its parameters, QoS, messages and diagnostics (the rest is ROS-free)."""
