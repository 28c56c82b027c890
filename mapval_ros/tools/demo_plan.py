"""What ``mapval demo`` plays, found and checked before anything starts: the sample bag, its map, its frames.

The sample is ``bags/`` in the source tree, one given, or one generated on the
spot from the synthetic town (``mapval synth`` then ``mapval convert``, as
bags/README.md says). :func:`prepare` checks the bag, its topics and the map;
frames are named by their index in the bag (the order of the segmentation
messages) beside their header stamp. No ROS here: the bag is read with rosbags.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypedDict, cast

import yaml

from ..errors import MapvalError

if TYPE_CHECKING:
    from ..bag.messages import Header

#: The topics of a converted bag the node reads, by the node's (remappable) input name.
BAG_TOPICS = {"camera_info": "/camera/camera_info", "fix": "/gps/fix", "heading": "/gps/heading"}
CAMERA_IMAGE_TOPIC = "/camera/image_raw"
SEGMENTATION_TOPICS = {"prediction": "/segmentation/prediction", "ground_truth": "/segmentation/ground_truth"}


class DemoError(MapvalError):
    """The demo could not run: no sample, a process that did not start or died."""


@dataclass(frozen=True)
class Sample:
    bag: Path
    map_file: Path
    params: Path | None


@dataclass(frozen=True)
class DemoPlan:
    """What the demo will play, checked before anything starts: the sample, the topic, the frames' stamps."""

    sample: Sample
    segmentation_topic: str
    counts: dict[str, int]
    #: Header stamps (``sec.nanosec``) of the segmentation frames in bag order: frame k is the k-th.
    frame_stamps: tuple[str, ...]
    rate: float

    def frame_of(self, stamp: str) -> int | None:
        return self._index.get(stamp)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {s: k for k, s in enumerate(self.frame_stamps)}


def bag_message_counts(bag: Path) -> dict[str, int]:
    """Messages per topic from a rosbag2 ``metadata.yaml``."""
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in info["topics_with_message_count"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise DemoError(f"{bag}: not a rosbag2 bag ({exc})") from exc


def sample_at(bag: Path, map_file: Path | None = None) -> Sample:
    """The bag ``bag`` with ``map_file``, or the OSM map in the bag folder or beside it."""
    if not (bag / "metadata.yaml").is_file():
        raise DemoError(f"{bag} is not a rosbag2 bag (no metadata.yaml)")
    if map_file is not None:
        return Sample(bag, map_file, _params_of(bag))
    maps = [
        p
        for folder in (bag, bag.parent)
        for p in sorted(folder.iterdir())
        if p.is_file() and p.name.endswith((".osm", ".osm.pbf", ".sqlite"))
    ]
    if not maps:
        raise DemoError(f"no map (.osm, .osm.pbf, .sqlite) in or beside {bag}; pass --map")
    return Sample(bag, maps[0], _params_of(bag))


def _params_of(bag: Path) -> Path | None:
    params = bag / "mapval_params.yaml"
    return params if params.is_file() else None


def find_sample(root: Path) -> Sample | None:
    """The first bag under ``root`` (a folder with metadata.yaml) with a map in it or beside it."""
    if not root.is_dir():
        return None
    for metadata in sorted(root.rglob("metadata.yaml")):
        try:
            return sample_at(metadata.parent)
        except DemoError:
            continue
    return None


#: How the sample bag in bags/ was made (bags/README.md has the same as commands): ``mapval synth``
#: with these arguments, then ``mapval convert --compress zstd``. Its error schedule makes the demo
#: raise and clear a false-positive and a false-negative alarm, and with the latter the dice alarm.
class _SynthArgs(TypedDict):
    frames: int
    size: tuple[int, int]
    seed: int
    errors: str


SAMPLE_SYNTH: _SynthArgs = {
    "frames": 20,
    "size": (512, 256),
    "seed": 5,
    "errors": "none*2,fp:16x4*4,none*5,fn:16x3.5*4,none*5",
}


def generate_sample(work: Path) -> Sample:
    """The sample bag of bags/, made here and now (the same messages): for an install without bags/."""
    from ..bag.convert import ConvertOptions, convert
    from ..synth.generate import synthesize
    from ..synth.truth import PREDICTIONS_DIR

    dataset = work / "cityscapes"
    synthesize(dataset, **SAMPLE_SYNTH)
    bags = work / "bags"
    convert(dataset, ConvertOptions(out=bags, predictions=dataset / PREDICTIONS_DIR, compress="zstd", force=True))
    metadata = sorted(bags.rglob("metadata.yaml"))
    if not metadata:
        raise DemoError(f"converting the generated dataset in {dataset} wrote no bag")
    bag = metadata[0].parent
    return Sample(bag, dataset / "town.osm", _params_of(bag))


class Stamp(Protocol):
    """A ``builtin_interfaces/Time``, as rclpy and rosbags both give it."""

    sec: int
    nanosec: int


class _Stamped(Protocol):
    header: Header


def frame_stamps(bag: Path, topic: str) -> tuple[str, ...]:
    """Header stamps of the messages on ``topic`` in bag order (what the node's diagnostics are stamped with)."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    from ..bag.messages import TYPESTORE

    try:
        with Reader(bag) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            return tuple(
                # deserialize_cdr gives an object of the topic's class; a frame topic's messages have a header.
                stamp_key(cast(_Stamped, TYPESTORE.deserialize_cdr(data, conn.msgtype)).header.stamp)
                for conn, _, data in reader.messages(connections=connections)
            )
    except (ReaderError, OSError) as exc:
        raise DemoError(f"cannot read {bag}: {exc}") from None


def stamp_key(stamp: Stamp) -> str:
    return f"{stamp.sec}.{stamp.nanosec:09d}"


def prepare(sample: Sample, segmentation: str = "prediction", rate: float = 1.0) -> DemoPlan:
    """Check what the demo needs before it starts a process or writes a file: the bag and its topic, the map
    (opened once, as the node will); a :class:`MapvalError` with the reason otherwise."""
    from ..map import open_map

    seg_topic = SEGMENTATION_TOPICS[segmentation]
    counts = bag_message_counts(sample.bag)
    if seg_topic not in counts:
        raise DemoError(f"{sample.bag} has no {seg_topic} (topics: {', '.join(sorted(counts))})")
    open_map(sample.map_file).close()
    return DemoPlan(sample, seg_topic, counts, frame_stamps(sample.bag, seg_topic), rate)
