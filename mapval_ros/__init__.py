"""mapval_ros: street-map based validation of semantic segmentation.

One subpackage per layer, ROS-free below the node: :mod:`~mapval_ros.validation`
(camera, BEV, metrics, ``FrameValidator``), :mod:`~mapval_ros.runtime` (the online
runtime under the node), :mod:`~mapval_ros.dataset` (Cityscapes-layout frames and
their poses), :mod:`~mapval_ros.map` (roads, tiles), :mod:`~mapval_ros.localize`
(the GPS correction), :mod:`~mapval_ros.bag` (MCAP bags), :mod:`~mapval_ros.synth`
(generated data). Over them the rclpy layer, :mod:`~mapval_ros.node` and
:mod:`~mapval_ros.tools`, and the ``mapval`` command line, :mod:`~mapval_ros.cli`.
Nothing outside ``node`` and ``tools`` imports rclpy (test/test_layout.py).
"""

__version__ = "0.1.0"
