"""The node's sensor_msgs in and out: what a fix, heading, segmentation or camera image says; the messages it sends.

Reading (:func:`fix_problem`, :func:`heading_yaw`, :func:`segmentation_labels`, :func:`frame_labels`,
:func:`camera_rgb`) only checks and converts, with the reason for a message
that cannot be used; the pixel conventions are :mod:`mapval_ros.image_messages.rosimage`'s.
"""

from __future__ import annotations

import array
import math

import cv2
import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CompressedImage, Image, Imu, NavSatFix, NavSatStatus
from std_msgs.msg import Header

from ..errors import MapvalError
from ..geo import GeoPose, quaternion_to_yaw
from ..image_messages.compressed_image import compressed_to_rgb
from ..image_messages.rosimage import ENCODINGS, image_to_array, to_rgb
from ..runtime.alarms import Level
from ..runtime.inputs import InputMonitor
from ..runtime.status import StatusBuilder, add_label_check
from ..validation.labels import decode_labels_counted

#: Image encodings each label encoding accepts (mono labels as 8-bit, colour in either channel order).
_ACCEPTED = {"labelIds": ("mono8", "8UC1"), "trainIds": ("mono8", "8UC1"), "color": ("rgb8", "bgr8", "8UC3")}
_FIX_STATUS = {NavSatStatus.STATUS_NO_FIX: "NO_FIX"}


def stamp_seconds(stamp: Time) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def fix_problem(msg: NavSatFix) -> str:
    """Why a fix cannot place the vehicle ("" when it can)."""
    if msg.status.status < NavSatStatus.STATUS_FIX:
        return f"status {_FIX_STATUS.get(msg.status.status, msg.status.status)}: no position"
    if not (math.isfinite(msg.latitude) and math.isfinite(msg.longitude)):
        return f"non-finite position: latitude {msg.latitude}, longitude {msg.longitude}"
    if abs(msg.latitude) > 90.0 or abs(msg.longitude) > 180.0:
        return f"position out of range: latitude {msg.latitude}, longitude {msg.longitude}"
    return ""


def heading_yaw(msg: Imu) -> float:
    """ENU yaw of an Imu orientation; ValueError with the reason when it has none or is not a rotation."""
    if msg.orientation_covariance[0] == -1.0:
        raise ValueError("orientation_covariance[0] is -1: the message carries no orientation")
    q = msg.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if math.isfinite(norm) and norm > 1e-9 and abs(norm - 1.0) > 0.01:
        raise ValueError(f"orientation quaternion has norm {norm:.4g}, not 1: not a rotation")
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def segmentation_labels(msg: Image, encoding: str) -> tuple[np.ndarray, int]:
    """(labelIds, pixels that were no label of ``encoding``) of a segmentation image in label ``encoding``;
    MapvalError when the message cannot carry them."""
    if msg.encoding not in _ACCEPTED[encoding]:
        raise MapvalError(
            f"image encoding {msg.encoding!r} does not carry label_encoding {encoding!r} "
            f"(expected {' or '.join(_ACCEPTED[encoding])})"
        )
    pixels = image_to_array(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)
    return decode_labels_counted(pixels, "color_bgr" if msg.encoding == "bgr8" else encoding)


def frame_labels(msg: Image, encoding: str, inputs: InputMonitor, status: StatusBuilder) -> np.ndarray | None:
    """The frame's labelIds, its unknown label values said in ``status`` (:func:`add_label_check`); or None after
    rejecting a message that cannot carry labels (counted in ``inputs``, ERROR in ``status``)."""
    try:
        labels, unknown = segmentation_labels(msg, encoding)
    except MapvalError as exc:
        inputs.reject("segmentation", str(exc))
        status.summary(Level.ERROR, f"segmentation rejected: {exc}")
        return None
    add_label_check(status, unknown, labels.size, encoding)
    return labels


def camera_rgb(image: Image | CompressedImage, width: int, height: int) -> np.ndarray:
    """A camera image as contiguous RGB of ``width`` × ``height`` (the mask's size); MapvalError when unreadable."""
    if isinstance(image, CompressedImage):
        rgb = compressed_to_rgb(image.format, image.data)
    else:
        rgb = to_rgb(
            image_to_array(image.height, image.width, image.encoding, image.is_bigendian, image.step, image.data),
            image.encoding,
        )
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb)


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
