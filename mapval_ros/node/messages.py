"""The node's sensor_msgs out (overlays, the corrected fix) and the camera images it keeps by stamp.

What an incoming fix, heading, segmentation or camera image says is read by :mod:`mapval_ros.runtime.reading`
(ROS-free, so ``mapval validate --bag`` reads recorded messages with the same code).
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CompressedImage, Image, NavSatFix, NavSatStatus
from std_msgs.msg import Header

from ..errors import MapvalError
from ..geo import GeoPose
from ..image_messages.rosimage import ENCODINGS
from ..runtime.reading import camera_rgb


def rgb8_image(header: Header, image: np.ndarray) -> Image:
    """An H×W×3 uint8 RGB array as an ``rgb8`` Image with ``header``."""
    out = Image()
    out.header = header
    out.height, out.width = int(image.shape[0]), int(image.shape[1])
    out.encoding = "rgb8"
    out.is_bigendian = 0
    out.step = out.width * ENCODINGS["rgb8"].pixel_bytes
    data = array.array("B")
    data.frombytes(image.reshape(-1).data)  # one memcpy; assigning bytes would go element-wise
    out.data = data
    return out


def corrected_fix(stamp: Time, pose: GeoPose, covariance: np.ndarray) -> NavSatFix:
    """The tracked pose as a fix of the vehicle origin (``base_link``), its east/north covariance in m²."""
    fix = NavSatFix()
    fix.header.stamp = stamp
    fix.header.frame_id = "base_link"  # the corrected position is the vehicle origin, not the antenna
    fix.status.status = NavSatStatus.STATUS_FIX
    fix.latitude, fix.longitude, fix.altitude = pose.lat, pose.lon, math.nan
    cov = covariance
    fix.position_covariance = [
        float(cov[0, 0]),
        float(cov[0, 1]),
        0.0,
        float(cov[1, 0]),
        float(cov[1, 1]),
        0.0,
        0.0,
        0.0,
        0.0,
    ]
    fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_APPROXIMATED
    return fix


class CameraImages:
    """The last few camera images by stamp: the frame with the same stamp draws its camera overlay on one."""

    #: The frame usually comes a few tens of milliseconds after its image.
    KEPT = 8

    def __init__(self) -> None:
        self._images: dict[tuple[int, int], Image | CompressedImage] = {}

    def keep(self, msg: Image | CompressedImage) -> None:
        self._images[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = msg
        while len(self._images) > self.KEPT:
            self._images.pop(next(iter(self._images)))

    def rgb_for(self, frame: Image) -> tuple[np.ndarray | None, str]:
        """The image with ``frame``'s stamp as RGB at the frame's size, or None and why there is none."""
        image = self._images.get((frame.header.stamp.sec, frame.header.stamp.nanosec))
        if image is None:
            return None, "none with the frame's stamp"
        try:
            return camera_rgb(image, frame.width, frame.height), ""
        except MapvalError as exc:
            return None, f"rejected: {exc}"
