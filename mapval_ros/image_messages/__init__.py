"""``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage`` to numpy arrays and back, without ROS.

The node (rclpy messages) and the bag converter (rosbags messages) read and write
the same images, so the conventions sit below both: :mod:`.rosimage` for raw
images (encodings, ``step``, byte order), :mod:`.compressed_image` for what
image_transport's ``compressed`` transport sends. Nothing here imports rclpy.
"""
