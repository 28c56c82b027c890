"""mapval_ros: street-map based validation of semantic segmentation.

The package is a ROS-free library (map, camera/BEV, metrics, localization,
datasets) with a thin rclpy layer in :mod:`mapval_ros.node` and the ``mapval``
command line in :mod:`mapval_ros.cli`. Nothing outside ``node`` and the ROS
tools imports rclpy.
"""

__version__ = "0.1.0"
