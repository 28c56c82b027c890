"""What a conversion is asked to do: the options of ``mapval convert``, its topics, and their checks."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

from ..errors import MapvalError, ParameterError
from ..validation.labels import LABEL_ENCODINGS
from . import type_names as msgs

COMPRESSIONS = ("none", "zstd")
#: How camera images go into a bag: decoded ``sensor_msgs/Image`` rgb8, the dataset's own PNG bytes as
#: ``sensor_msgs/CompressedImage`` on ``<image topic>/compressed`` (image_transport's name), or not at all.
IMAGE_MODES = ("raw", "png", "none")
#: image_transport's suffix of the compressed transport's topic.
COMPRESSED_SUFFIX = "/compressed"


class BagError(MapvalError):
    """A conversion that cannot start or finish: output exists, bad options, no frame, a failed frame with strict."""


@dataclass(frozen=True)
class TopicNames:
    """The topic of each stream; the demo remaps the node's inputs onto the defaults."""

    image: str = "/camera/image_raw"
    camera_info: str = "/camera/camera_info"
    ground_truth: str = "/segmentation/ground_truth"
    prediction: str = "/segmentation/prediction"
    fix: str = "/gps/fix"
    fix_corrected: str = "/gps/fix_corrected"
    heading: str = "/gps/heading"
    twist: str = "/vehicle/twist"
    tf_static: str = "/tf_static"
    frame_name: str = "/mapval/frame_name"

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def with_overrides(self, overrides: dict[str, str]) -> TopicNames:
        unknown = sorted(set(overrides) - set(self.keys()))
        if unknown:
            raise BagError(f"unknown topic key {', '.join(unknown)} (keys: {', '.join(self.keys())})")
        bad = [name for name in overrides.values() if not name.startswith("/") or " " in name]
        if bad:
            raise BagError(f"topic names must be absolute: {', '.join(bad)}")
        return replace(self, **overrides)


#: The message type of each stream, in the order a frame's messages are written (``image`` with --images raw).
TOPIC_TYPES = {
    "tf_static": msgs.TF_MESSAGE,
    "frame_name": msgs.STRING,
    "fix": msgs.NAV_SAT_FIX,
    "fix_corrected": msgs.NAV_SAT_FIX,
    "heading": msgs.IMU,
    "twist": msgs.TWIST_STAMPED,
    "camera_info": msgs.CAMERA_INFO,
    "image": msgs.IMAGE,
    "ground_truth": msgs.IMAGE,
    "prediction": msgs.IMAGE,
}


@dataclass(frozen=True)
class ConvertOptions:
    out: Path
    split: str = "all"
    cities: Sequence[str] | None = None
    predictions: Path | None = None
    prediction_encoding: str = "labelIds"
    poses: Path | None = None
    images: str = "raw"
    compress: str = "none"
    rate: float = 1.0
    force: bool = False
    strict: bool = False
    topics: TopicNames = TopicNames()
    workers: int = 0  # 0: one per core

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ParameterError("rate", f"must be a positive number of frames per second, got {self.rate}")
        if self.compress not in COMPRESSIONS:
            raise ParameterError("compress", f"must be one of {', '.join(COMPRESSIONS)}, got {self.compress!r}")
        if self.images not in IMAGE_MODES:
            raise ParameterError("images", f"must be one of {', '.join(IMAGE_MODES)}, got {self.images!r}")
        if self.prediction_encoding not in LABEL_ENCODINGS:
            raise BagError(f"prediction encoding must be one of {', '.join(LABEL_ENCODINGS)}")
        if self.workers < 0:
            raise BagError(f"workers must be ≥ 0, got {self.workers}")

    def streams(self, corrected: bool) -> dict[str, tuple[str, str]]:
        """key → (topic, message type) of every stream this conversion writes, in writing order."""
        wanted = (
            ["tf_static", "frame_name", "fix"]
            + (["fix_corrected"] if corrected else [])
            + ["heading", "twist", "camera_info"]
        )
        wanted += (["image"] if self.images != "none" else []) + ["ground_truth"]
        wanted += ["prediction"] if self.predictions is not None else []
        streams = {key: (getattr(self.topics, key), TOPIC_TYPES[key]) for key in wanted}
        if self.images == "png":
            streams["image"] = (self.topics.image + COMPRESSED_SUFFIX, msgs.COMPRESSED_IMAGE)
        return streams
