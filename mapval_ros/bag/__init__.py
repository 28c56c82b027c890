"""rosbag2 bags without ROS: Cityscapes frames as standard ROS 2 messages (rosbags, Jazzy typestore).

``messages`` builds and serialises the messages; ``convert`` writes one MCAP bag per city.
Nothing here imports rclpy: the bags are made on any machine and played by
``mapval replay`` (``mapval_ros.tools.replay``) or ``ros2 bag play``.
"""
