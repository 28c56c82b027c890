"""What an incoming fix, heading, segmentation or camera image says, checked, for the node and for recorded bags.

Messages are read by their fields only (duck-typed), so the same functions take
rclpy's messages in the node and rosbags' deserialised ones in ``mapval validate
--bag`` (ROS 2 and ROS 1 definitions alike: these fields are the same in both).
Each check gives the reason a message cannot be used, so a caller can report it
and go on; the pixel conventions are :mod:`mapval_ros.image_messages`.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..errors import MapvalError
from ..geo import quaternion_to_yaw
from ..image_messages.compressed_image import codec_and_swap, compressed_to_rgb
from ..image_messages.rosimage import ImageEncodingError, image_to_array, to_rgb
from ..validation.labels import decode_labels_counted
from .alarms import Level
from .inputs import InputMonitor
from .pose_buffer import PoseBuffer
from .status import StatusBuilder, add_label_check

#: Image encodings each label encoding accepts (mono labels as 8 or 16 bits, colour in either channel order).
_MONO = ("mono8", "8UC1", "mono16", "16UC1")
_ACCEPTED = {"labelIds": _MONO, "trainIds": _MONO, "color": ("rgb8", "bgr8", "8UC3")}
#: What a 16-bit label value above 255 is read as: a value that is no label of either mono encoding, so it is
#: counted with the others that are none (``label_pixels_unknown``).
_NO_LABEL = 254
#: ``sensor_msgs/NavSatStatus`` (the same values in ROS 1 and ROS 2).
STATUS_NO_FIX, STATUS_FIX = -1, 0
_FIX_STATUS = {STATUS_NO_FIX: "NO_FIX"}
#: The encoding OpenCV's decoder gives a label PNG of each channel count and depth (colour in BGR order).
_PNG_ENCODINGS = {(1, np.dtype(np.uint8)): "mono8", (3, np.dtype(np.uint8)): "bgr8", (1, np.dtype(np.uint16)): "mono16"}


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (``sec``, ``nanosec``) in seconds."""
    return float(stamp.sec + 1e-9 * stamp.nanosec)


def fix_problem(msg: Any) -> str:
    """Why a ``sensor_msgs/NavSatFix`` cannot place the vehicle ("" when it can)."""
    if msg.status.status < STATUS_FIX:
        return f"status {_FIX_STATUS.get(msg.status.status, msg.status.status)}: no position"
    if not (math.isfinite(msg.latitude) and math.isfinite(msg.longitude)):
        return f"non-finite position: latitude {msg.latitude}, longitude {msg.longitude}"
    if abs(msg.latitude) > 90.0 or abs(msg.longitude) > 180.0:
        return f"position out of range: latitude {msg.latitude}, longitude {msg.longitude}"
    return ""


def heading_yaw(msg: Any) -> float:
    """ENU yaw of a ``sensor_msgs/Imu`` orientation; ValueError with the reason when it has none or is no rotation."""
    if msg.orientation_covariance[0] == -1.0:
        raise ValueError("orientation_covariance[0] is -1: the message carries no orientation")
    q = msg.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if math.isfinite(norm) and norm > 1e-9 and abs(norm - 1.0) > 0.01:
        raise ValueError(f"orientation quaternion has norm {norm:.4g}, not 1: not a rotation")
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def take_fix(msg: Any, inputs: InputMonitor, poses: PoseBuffer) -> bool:
    """A fix as the node takes it: counted, rejected with the reason, or added to the poses; True when added."""
    inputs.arrived("fix")
    reason = fix_problem(msg)
    if reason:
        inputs.reject("fix", reason)
        return False
    poses.add_fix(stamp_seconds(msg.header.stamp), msg.latitude, msg.longitude)
    return True


def take_heading(msg: Any, inputs: InputMonitor, poses: PoseBuffer) -> None:
    """A heading as the node takes it: counted, rejected with the reason, or added to the poses."""
    inputs.arrived("heading")
    try:
        yaw = heading_yaw(msg)
    except ValueError as exc:
        inputs.reject("heading", str(exc))
        return
    poses.add_heading(stamp_seconds(msg.header.stamp), yaw)


def png_label_pixels(msg: Any) -> tuple[np.ndarray, str]:
    """The pixels of a ``sensor_msgs/CompressedImage`` segmentation and the image encoding they have.

    It must be PNG, which keeps label values exactly (a JPEG does not)."""
    codec, _ = codec_and_swap(msg.format)
    if codec != "png":
        raise ImageEncodingError(f"CompressedImage format {msg.format!r} is not PNG: only PNG keeps label values")
    buffer = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) else msg.data
    pixels = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if buffer.size else None
    if pixels is None:
        raise ImageEncodingError(f"CompressedImage data ({buffer.size} bytes) is not a readable png file")
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    encoding = _PNG_ENCODINGS.get((channels, pixels.dtype))
    if encoding is None:
        raise ImageEncodingError(f"a PNG of {channels} channels of {pixels.dtype} carries no labels")
    return pixels, encoding


def _check_carries(image_encoding: str, encoding: str) -> None:
    if image_encoding not in _ACCEPTED[encoding]:
        raise MapvalError(
            f"image encoding {image_encoding!r} does not carry label_encoding {encoding!r} "
            f"(expected one of {', '.join(_ACCEPTED[encoding])})"
        )


def segmentation_labels(msg: Any, encoding: str) -> tuple[np.ndarray, int]:
    """(labelIds, pixels that were no label of ``encoding``) of a segmentation ``Image`` or PNG ``CompressedImage``
    in label ``encoding``; MapvalError when the message cannot carry them (the encoding is checked first)."""
    if hasattr(msg, "format"):
        pixels, image_encoding = png_label_pixels(msg)
        _check_carries(image_encoding, encoding)
    else:
        image_encoding = msg.encoding
        _check_carries(image_encoding, encoding)
        pixels = image_to_array(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)
    if pixels.dtype.itemsize == 2:  # label values in 16 bits (some networks write them so)
        pixels = np.where(pixels > 255, _NO_LABEL, pixels).astype(np.uint8)
    return decode_labels_counted(pixels, "color_bgr" if image_encoding == "bgr8" else encoding)


def frame_labels(msg: Any, encoding: str, inputs: InputMonitor, status: StatusBuilder) -> np.ndarray | None:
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


def camera_rgb(image: Any, width: int, height: int) -> np.ndarray:
    """A camera image (``Image`` or ``CompressedImage``) as contiguous RGB of ``width`` × ``height`` (the mask's
    size); MapvalError when unreadable."""
    if hasattr(image, "format"):
        rgb = compressed_to_rgb(image.format, image.data)
    else:
        rgb = to_rgb(
            image_to_array(image.height, image.width, image.encoding, image.is_bigendian, image.step, image.data),
            image.encoding,
        )
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb)
