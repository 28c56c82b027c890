"""One Cityscapes frame as the CDR bytes of its ROS 2 messages, and the bag's per-city messages and files.

A frame's messages are built in a worker process (:func:`encode_frame`). Images
stay in two parts, their CDR head and their payload (decoded pixels, or a PNG
file's bytes), joined only where they are written (a shared slot), so the
payload is copied once instead of into a message, its CDR buffer and then the slot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..dataset import FrameRef, read_image, read_label_png
from ..errors import DatasetError
from ..geo import GeoPose, yaw_to_quaternion
from ..runtime.settings import NODE_NAME
from ..validation.camera import CameraModel
from . import messages as msgs
from . import png

PARAMS_FILE = "mapval_params.yaml"


@dataclass(frozen=True)
class FrameJob:
    """Everything a worker needs to turn one frame into serialised messages (picklable)."""

    ref: FrameRef  # names the frame; its files, as checked, are the fields below
    label_ids: Path
    image: Path | None  # the camera image, None when the bag carries none (``images`` "none")
    stamp_ns: int
    camera: CameraModel
    vehicle: tuple[float, float, float, float, float]  # lat, lon, yaw (ENU rad), speed, yaw rate
    prediction: Path | None
    prediction_encoding: str
    corrected: GeoPose | None
    images: str  # an options.IMAGE_MODES value


@dataclass(frozen=True)
class ImagePart:
    """A ``sensor_msgs/Image`` as its CDR head and its decoded pixels."""

    head: bytes
    pixels: np.ndarray

    @property
    def nbytes(self) -> int:
        return len(self.head) + self.pixels.nbytes

    def write_into(self, out: memoryview) -> None:
        out[: len(self.head)] = self.head
        np.copyto(
            np.frombuffer(out, np.uint8, self.pixels.nbytes, len(self.head)).reshape(self.pixels.shape), self.pixels
        )


@dataclass(frozen=True)
class PngFilePart:
    """A ``sensor_msgs/CompressedImage`` as its CDR head and a PNG file, read (and checked) into place."""

    head: bytes
    path: Path
    size: int

    @property
    def nbytes(self) -> int:
        return len(self.head) + self.size

    def write_into(self, out: memoryview) -> None:
        out[: len(self.head)] = self.head
        data = out[len(self.head) : self.nbytes]
        try:
            with open(self.path, "rb", buffering=0) as handle:
                read = handle.readinto(data)
        except OSError as exc:
            raise DatasetError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        if read != self.size:
            raise DatasetError(f"{self.path} changed while it was being read")
        png.check_container(data, self.path)


#: The messages of one frame: (stream key, CDR bytes or an image still to be joined), in writing order.
FrameMessages = list[tuple[str, "bytes | ImagePart | PngFilePart"]]


def part_bytes(part: bytes | ImagePart | PngFilePart) -> bytes | bytearray:
    """The whole message, joined in a buffer of its own (for a frame that does not fit its slot)."""
    if isinstance(part, bytes):
        return part
    out = bytearray(part.nbytes)
    part.write_into(memoryview(out))
    return out


def encode_frame(job: FrameJob) -> FrameMessages:
    """Decode one frame's label PNGs and build its messages (runs in a worker process).

    The frame's name comes first, then the pose messages, so an online consumer has
    the name and the pose of time t when the images of time t arrive. A missing or undecodable file raises
    DatasetError naming it. CameraInfo describes the ground-truth image: the
    calibration is for Cityscapes' 2048×1024, and a smaller image (the same
    camera, resized) gets scaled intrinsics.
    """
    ns = job.stamp_ns
    labels = read_label_png(job.label_ids, "labelIds")
    height, width = labels.shape
    lat, lon, yaw, speed, yaw_rate = job.vehicle
    out: FrameMessages = [
        ("frame_name", _cdr(msgs.frame_name(job.ref.name))),
        ("fix", _cdr(msgs.nav_sat_fix(ns, lat, lon))),
    ]
    if job.corrected is not None:
        out.append(("fix_corrected", _cdr(msgs.nav_sat_fix(ns, job.corrected.lat, job.corrected.lon))))
    out.append(("heading", _cdr(msgs.heading_imu(ns, yaw_to_quaternion(yaw), yaw_rate))))
    out.append(("twist", _cdr(msgs.twist(ns, speed, yaw_rate))))
    camera = job.camera if job.camera.image_size == (width, height) else job.camera.scaled(width, height)
    out.append(("camera_info", _cdr(msgs.camera_info(ns, width, height, camera.fx, camera.fy, camera.u0, camera.v0))))
    if job.image is not None and job.images == "raw":
        rgb = read_image(job.image)
        _check_size(job, rgb.shape[1], rgb.shape[0], width, height)
        out.append(("image", ImagePart(msgs.image_head(ns, height, width, "rgb8"), rgb)))
    elif job.image is not None:
        out.append(("image", png_image_part(job, job.image, ns, width, height)))
    out.append(("ground_truth", ImagePart(msgs.image_head(ns, height, width, "mono8"), labels)))
    if job.prediction is not None:
        predicted = read_label_png(job.prediction, job.prediction_encoding)
        predicted_height, predicted_width = predicted.shape
        out.append(
            ("prediction", ImagePart(msgs.image_head(ns, predicted_height, predicted_width, "mono8"), predicted))
        )
    return out


def png_image_part(job: FrameJob, image: Path, ns: int, width: int, height: int) -> PngFilePart:
    """The camera image as its PNG file, which must hold 8-bit RGB (what the message's format string says)."""
    header = png.read_header(image)
    if header is None:
        raise DatasetError(f"{image}: not a readable PNG file")
    if (header.bit_depth, header.color_type) != (8, png.COLOR_RGB):
        raise DatasetError(
            f"{image}: {{images}} png stores 8-bit RGB PNGs as they are; this one has bit depth "
            f"{header.bit_depth}, colour type {header.color_type} (use {{images}} raw)",
            parameters=("images",),
        )
    _check_size(job, header.width, header.height, width, height)
    size = image.stat().st_size
    return PngFilePart(msgs.compressed_image_head(ns, size), image, size)


def _check_size(job: FrameJob, image_width: int, image_height: int, width: int, height: int) -> None:
    if (image_width, image_height) != (width, height):
        raise DatasetError(
            f"{job.image}: image is {image_width}×{image_height} but its labels {job.label_ids} are {width}×{height}"
        )


def _cdr(msg: msgs.Message) -> bytes:
    return bytes(msgs.serialize(msg))


def tf_static_message(camera: CameraModel, ns: int) -> msgs.TFMessage:
    """base_link → camera from the extrinsics (R = Rz·Ry·Rx, camera.py), camera → camera_optical fixed."""
    mount = msgs.transform(
        ns, msgs.FRAME_BASE, msgs.FRAME_CAMERA, camera.position, msgs.rotation_to_quaternion(camera.rotation)
    )
    optical = msgs.transform(
        ns, msgs.FRAME_CAMERA, msgs.FRAME_OPTICAL, (0.0, 0.0, 0.0), msgs.rotation_to_quaternion(msgs.OPTICAL_IN_CAMERA)
    )
    return msgs.tf_message([mount, optical])


def params_yaml(camera: CameraModel) -> str:
    """The node's parameters file: camera extrinsics (floats, as ROS parameter types are strict)."""
    params = {
        NODE_NAME: {
            "ros__parameters": {
                "camera": {name: float(getattr(camera, name)) for name in ("x", "y", "z", "roll", "pitch", "yaw")},
                "label_encoding": "labelIds",
            }
        }
    }
    head = (
        "# Camera extrinsics of this bag (Cityscapes vehicle frame: x forward, y left, z up, origin on the\n"
        "# ground below the rear axle; metres and radians). Load with: --ros-args --params-file <this file>\n"
    )
    return head + yaml.safe_dump(params, sort_keys=False, default_flow_style=False)
