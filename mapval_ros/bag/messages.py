"""The ROS 2 messages of a Cityscapes frame, built and CDR-serialised with rosbags' Jazzy typestore.

One function per message; each says where its numbers come from and what a
field means when Cityscapes does not measure it. Frames (REP-105):

- ``base_link``: the Cityscapes vehicle frame (ISO 8855: x forward, y left, z up,
  origin on the ground below the rear-axle centre);
- ``camera``: the Cityscapes camera frame, same axis order as the vehicle
  (x forward), placed by the camera JSON extrinsics;
- ``camera_optical``: the same origin with the optical axes that
  ``sensor_msgs/CameraInfo`` requires (z forward, x right, y down); images and
  camera infos are stamped in it, so ROS tools project them correctly;
- ``gps``: the GNSS antenna; Cityscapes gives no lever arm, so ``/tf_static``
  carries no ``gps`` transform and the fix is taken as the vehicle position.

Uncertainties Cityscapes does not provide are stated here once, as constants,
and documented in docs/bags.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import ClassVar, Protocol

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores import ros2_jazzy

from ..runtime.compressed_image import PNG_RGB8_FORMAT
from ..runtime.rosimage import ENCODINGS
from .type_names import CAMERA_INFO as CAMERA_INFO  # the bag modules read the names from here
from .type_names import COMPRESSED_IMAGE as COMPRESSED_IMAGE
from .type_names import IMAGE as IMAGE
from .type_names import IMU as IMU
from .type_names import NAV_SAT_FIX as NAV_SAT_FIX
from .type_names import TF_MESSAGE as TF_MESSAGE
from .type_names import TWIST_STAMPED as TWIST_STAMPED

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# The typestore's message classes are these static definitions (``TYPESTORE.types[name]`` is the same class),
# so a type checker reads their fields.
Time = ros2_jazzy.builtin_interfaces__msg__Time
Quaternion = ros2_jazzy.geometry_msgs__msg__Quaternion
Transform = ros2_jazzy.geometry_msgs__msg__Transform
TransformStamped = ros2_jazzy.geometry_msgs__msg__TransformStamped
Twist = ros2_jazzy.geometry_msgs__msg__Twist
TwistStamped = ros2_jazzy.geometry_msgs__msg__TwistStamped
Vector3 = ros2_jazzy.geometry_msgs__msg__Vector3
CameraInfo = ros2_jazzy.sensor_msgs__msg__CameraInfo
CompressedImage = ros2_jazzy.sensor_msgs__msg__CompressedImage
Image = ros2_jazzy.sensor_msgs__msg__Image
Imu = ros2_jazzy.sensor_msgs__msg__Imu
NavSatFix = ros2_jazzy.sensor_msgs__msg__NavSatFix
NavSatStatus = ros2_jazzy.sensor_msgs__msg__NavSatStatus
RegionOfInterest = ros2_jazzy.sensor_msgs__msg__RegionOfInterest
Header = ros2_jazzy.std_msgs__msg__Header
TFMessage = ros2_jazzy.tf2_msgs__msg__TFMessage


FRAME_BASE = "base_link"
FRAME_CAMERA = "camera"
FRAME_OPTICAL = "camera_optical"
FRAME_GPS = "gps"

#: 1σ horizontal GNSS error (m). The paper searches 10–20 m around the fix because Cityscapes'
#: automotive GPS is off by a few metres (its dice rises from 0.50 to 0.88 after correction);
#: 5 m is that "few metres" as one standard deviation.
GPS_HORIZONTAL_SIGMA_M = 5.0
#: Cityscapes has no altitude: the fix carries NaN (as NavSatFix asks) and this variance (m², σ = 1 km),
#: so a consumer that fuses altitude gives it no weight.
GPS_ALTITUDE_VARIANCE_M2 = 1.0e6
#: 1σ of the GNSS course (gpsHeading) of a moving car, radians (5°).
HEADING_SIGMA_RAD = math.radians(5.0)
#: 1σ of the vehicle's yaw-rate sensor, rad/s.
YAW_RATE_SIGMA_RAD_S = 0.01
#: Variance for a quantity that is not measured but must be filled in (roll, pitch and their rates):
#: very large, the convention robot_localization and GNSS drivers use for "ignore this axis".
#: (``-1`` in element 0 would declare the *whole* field unknown, yaw included.)
UNMEASURED_VARIANCE = 1.0e6


def _qos(depth: int, durability: str) -> dict:
    """A reliable keep-last profile as rosbag2 records offered QoS (metadata version 9).

    Deadline, lifespan and lease 0 s: rmw's "unspecified", i.e. the defaults (infinite).
    """
    unspecified = {"sec": 0, "nsec": 0}
    return {
        "history": "keep_last",
        "depth": depth,
        "reliability": "reliable",
        "durability": durability,
        "deadline": unspecified,
        "lifespan": unspecified,
        "liveliness": "automatic",
        "liveliness_lease_duration": unspecified,
        "avoid_ros_namespace_conventions": False,
    }


#: Sensor topics: reliable, volatile, keep last 10 (what a camera/GNSS driver offers).
SENSOR_QOS = _qos(10, "volatile")
#: /tf_static: reliable, transient local, depth 1, as tf2's StaticTransformBroadcaster offers it.
STATIC_QOS = _qos(1, "transient_local")


def type_description(msgtype: str) -> tuple[str, str]:
    """The ``ros2msg`` definition of ``msgtype`` (with its dependencies) and its RIHS01 type hash."""
    msgdef, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
    return msgdef, TYPESTORE.hash_rihs01(msgtype)


class Message(Protocol):
    """A typestore message: an instance of one of its classes, which name their type."""

    __msgtype__: ClassVar[str]


def serialize(msg: Message) -> memoryview:
    """CDR bytes of a typestore message (little-endian, with the 4-byte encapsulation header)."""
    return TYPESTORE.serialize_cdr(msg, msg.__msgtype__)


def stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a bag time in nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def header(ns: int, frame_id: str) -> Header:
    return Header(stamp=stamp(ns), frame_id=frame_id)


def image_head(ns: int, height: int, width: int, encoding: str, frame_id: str = FRAME_OPTICAL) -> bytes:
    """The CDR bytes of a ``sensor_msgs/Image`` up to its pixels (little-endian, no row padding).

    ``data`` is the message's last field, a ``uint8`` sequence (a 4-byte length,
    no alignment), so the whole message is these bytes followed by the pixels:
    the converter writes the pixels straight into their destination instead of
    building the message and copying it.
    """
    step = width * ENCODINGS[encoding].pixel_bytes
    empty = Image(
        header=header(ns, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.empty(0, dtype=np.uint8),
    )
    head = bytearray(serialize(empty))
    head[-4:] = (step * height).to_bytes(4, "little")
    return bytes(head)


def compressed_image_head(
    ns: int, data_bytes: int, image_format: str = PNG_RGB8_FORMAT, frame_id: str = FRAME_OPTICAL
) -> bytes:
    """The CDR bytes of a ``sensor_msgs/CompressedImage`` up to its ``data`` (the compressed file's bytes).

    As :func:`image_head`: ``data`` is the last field, so the message is these
    bytes followed by the file's bytes, read straight into their destination.
    """
    empty = CompressedImage(header=header(ns, frame_id), format=image_format, data=np.empty(0, dtype=np.uint8))
    head = bytearray(serialize(empty))
    head[-4:] = data_bytes.to_bytes(4, "little")
    return bytes(head)


def camera_info(
    ns: int, width: int, height: int, fx: float, fy: float, u0: float, v0: float, frame_id: str = FRAME_OPTICAL
) -> CameraInfo:
    """A rectified pinhole camera: K from the intrinsics, D = 0 (plumb_bob), R = I, P = [K | 0].

    Cityscapes images are rectified, so the distortion is zero and the projection
    matrix is K itself (a monocular camera: no baseline term in P).
    """
    k = np.array([fx, 0.0, u0, 0.0, fy, v0, 0.0, 0.0, 1.0], dtype=np.float64)
    p = np.array([fx, 0.0, u0, 0.0, 0.0, fy, v0, 0.0, 0.0, 0.0, 1.0, 0.0], dtype=np.float64)
    roi = RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return CameraInfo(
        header=header(ns, frame_id),
        height=int(height),
        width=int(width),
        distortion_model="plumb_bob",
        d=np.zeros(5, dtype=np.float64),
        k=k,
        r=np.eye(3, dtype=np.float64).reshape(-1),
        p=p,
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def nav_sat_fix(ns: int, lat: float, lon: float, frame_id: str = FRAME_GPS) -> NavSatFix:
    """A GPS fix: status FIX, service GPS, no altitude (NaN), covariance APPROXIMATED.

    The covariance is diagonal, σ = :data:`GPS_HORIZONTAL_SIGMA_M` east and north;
    it is APPROXIMATED rather than DIAGONAL_KNOWN because it is an assumption about
    the receiver class, not a variance the receiver reported.
    """
    variance = GPS_HORIZONTAL_SIGMA_M**2
    covariance = np.diag([variance, variance, GPS_ALTITUDE_VARIANCE_M2]).reshape(-1)
    return NavSatFix(
        header=header(ns, frame_id),
        # rosbags' Jazzy NavSatFix is its Dashing class, annotated with Dashing's NavSatStatus; Jazzy's (this
        # typestore's) has the same fields and one constant more, so it serialises the same.
        status=NavSatStatus(status=NavSatStatus.STATUS_FIX, service=NavSatStatus.SERVICE_GPS),  # type: ignore[arg-type]
        latitude=float(lat),
        longitude=float(lon),
        altitude=math.nan,
        position_covariance=covariance.astype(np.float64),
        position_covariance_type=NavSatFix.COVARIANCE_TYPE_APPROXIMATED,
    )


def heading_imu(ns: int, quaternion: Sequence[float], yaw_rate: float, frame_id: str = FRAME_BASE) -> Imu:
    """The GNSS heading as ``sensor_msgs/Imu``: orientation = the ENU yaw quaternion, in ``base_link``.

    Only yaw is measured. Element 0 = -1 would tell a consumer to ignore the whole
    orientation, so instead roll and pitch (and their rates) get
    :data:`UNMEASURED_VARIANCE` and yaw its own variance. No acceleration is
    provided: ``linear_acceleration_covariance[0] = -1``, as the definition asks.
    """
    x, y, z, w = (float(c) for c in quaternion)
    no_acceleration = np.zeros(9, dtype=np.float64)
    no_acceleration[0] = -1.0
    return Imu(
        header=header(ns, frame_id),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
        orientation_covariance=np.diag([UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, HEADING_SIGMA_RAD**2]).reshape(-1),
        angular_velocity=Vector3(x=0.0, y=0.0, z=float(yaw_rate)),
        angular_velocity_covariance=np.diag(
            [UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, YAW_RATE_SIGMA_RAD_S**2]
        ).reshape(-1),
        linear_acceleration=Vector3(x=0.0, y=0.0, z=0.0),
        linear_acceleration_covariance=no_acceleration,
    )


def twist(ns: int, speed: float, yaw_rate: float, frame_id: str = FRAME_BASE) -> TwistStamped:
    """Vehicle odometry as ``geometry_msgs/TwistStamped`` in ``base_link``: linear.x = speed, angular.z = yaw rate."""
    return TwistStamped(
        header=header(ns, frame_id),
        twist=Twist(linear=Vector3(x=float(speed), y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=float(yaw_rate))),
    )


def transform(
    ns: int, parent: str, child: str, translation: Iterable[float], quaternion: Iterable[float]
) -> TransformStamped:
    """``geometry_msgs/TransformStamped``: the pose of ``child`` in ``parent``."""
    tx, ty, tz = (float(v) for v in translation)
    qx, qy, qz, qw = (float(v) for v in quaternion)
    return TransformStamped(
        header=header(ns, parent),
        child_frame_id=child,
        transform=Transform(
            translation=Vector3(x=tx, y=ty, z=tz),
            rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
        ),
    )


def tf_message(transforms: Sequence[TransformStamped]) -> TFMessage:
    return TFMessage(transforms=list(transforms))


#: The optical axes (z forward, x right, y down) as columns in the camera frame (x forward, y left, z up).
OPTICAL_IN_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rotation_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """A proper rotation matrix as a unit quaternion (x, y, z, w) with w ≥ 0 (Shepperd's method).

    The largest of the four candidate denominators is used, so the result is
    accurate for every rotation, including half turns.
    """
    m = np.asarray(rotation, dtype=np.float64)
    if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        raise ValueError(f"not a rotation matrix: {m.tolist()}")
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    best = int(np.argmax(candidates))
    if best == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s
    elif best == 1:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif best == 2:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    sign = 1.0 if w >= 0 else -1.0
    return (sign * x / norm, sign * y / norm, sign * z / norm, sign * w / norm)
