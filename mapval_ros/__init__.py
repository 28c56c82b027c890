"""mapval_ros: street-map based validation of semantic segmentation.

One subpackage per layer, ROS-free below the node, each importing only the ones
below it (the order is ``FLOORS`` in test/test_layout.py, which fails on an import
that runs up): :mod:`~mapval_ros.map` (roads, tiles) and
:mod:`~mapval_ros.image_messages` (image messages to arrays and back);
:mod:`~mapval_ros.validation` (camera, BEV, metrics, ``FrameValidator``);
:mod:`~mapval_ros.dataset` (Cityscapes-layout frames, their poses, the frame loop);
:mod:`~mapval_ros.localize` (the GPS correction); :mod:`~mapval_ros.runtime` (the
online runtime under the node), :mod:`~mapval_ros.study` (the paper's dataset
study) and :mod:`~mapval_ros.synth` (generated data); :mod:`~mapval_ros.bag` (MCAP
bags). Over them the rclpy layer, :mod:`~mapval_ros.node` and
:mod:`~mapval_ros.tools`, and the ``mapval`` command line, :mod:`~mapval_ros.cli`.
Nothing outside ``node`` and ``tools`` imports rclpy.
"""

__version__ = "0.1.0"
