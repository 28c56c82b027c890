"""The ROS-free online runtime under the node: frames, poses, tiles, alarms and statuses over time.

Fixes and headings go into the :mod:`.pose_buffer`, map tiles are cut ahead of
need by the :mod:`.tile_holder`, a frame is validated by the :mod:`.frame` processor
at the pose and on the tile :mod:`.locate` finds, and its metrics drive the
:mod:`.alarms`; :mod:`.status` assembles the diagnostics the node publishes.
:mod:`.settings` holds the node's parameters. The image-message conventions are
:mod:`mapval_ros.image_messages`'s, below this and the converter. Nothing here imports rclpy.
"""
