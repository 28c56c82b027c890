"""A rosbag2 ``metadata.yaml``, read without trusting it: what the bag's files are, and what it says they hold.

What playing needs from it is the storage and the list of files; a broken
one of those is an error. What it says of each topic (type, QoS, message
count) is checked against the MCAP files, which describe themselves and are
what gets played: a topic entry that is malformed or disagrees with the
files is reported, not obeyed (``reader``).

Written (:func:`bag_information`) as rosbag2 Jazzy writes it, version
:data:`METADATA_VERSION`, for the converter's ``writer``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TypeGuard

import yaml

from ..errors import MapvalError

#: A fully qualified ROS 2 topic name: '/'-separated tokens of letters, digits and '_', none starting with a digit.
TOPIC_NAME = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
#: A ROS 2 interface type name as rosbag2 records it: package/msg/Name.
TYPE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*")


class BagReadError(MapvalError):
    """A bag that cannot be read: missing or malformed metadata, an unreadable or damaged MCAP file."""


@dataclass(frozen=True)
class RecordedQos:
    """The part of a recorded QoS profile a replayer offers again."""

    reliable: bool = True
    transient_local: bool = False
    keep_all: bool = False
    depth: int = 10


@dataclass(frozen=True)
class TopicEntry:
    """One ``topics_with_message_count`` entry; None where the entry's field is missing or malformed."""

    name: str
    msgtype: str | None
    message_count: int | None
    qos: RecordedQos | None


@dataclass(frozen=True)
class BagMetadata:
    files: list[Path]
    topics: dict[str, TopicEntry]
    message_count: int | None
    problems: list[str]  # malformed entries, said once in the reader's warning


def read_metadata(bag: Path) -> BagMetadata:
    """``bag/metadata.yaml``: its files (inside ``bag``) and its topic entries; BagReadError if it is unusable."""
    path = bag / "metadata.yaml"
    if not path.is_file():
        raise BagReadError(
            f"{bag} is not a rosbag2 bag (no metadata.yaml)" if bag.is_dir() else f"{bag} is not a rosbag2 bag folder"
        )
    try:
        text = path.read_bytes().decode("utf-8")
        tree = yaml.safe_load(text)
    except OSError as exc:
        raise BagReadError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise BagReadError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise BagReadError(
            f"{path}: not valid YAML ({getattr(exc, 'problem', None) or 'syntax error'}{where})"
        ) from None
    except RecursionError:
        raise BagReadError(f"{path}: not valid YAML (nested too deeply)") from None
    info = tree.get("rosbag2_bagfile_information") if isinstance(tree, dict) else None
    if not isinstance(info, dict):
        raise BagReadError(f"{path}: no rosbag2_bagfile_information mapping")
    storage = info.get("storage_identifier")
    if storage != "mcap":
        raise BagReadError(f"{path}: storage {storage!r} is not supported (mapval replay plays MCAP bags)")
    if info.get("compression_mode") not in (None, "", "none"):
        raise BagReadError(
            f"{path}: compression mode {info['compression_mode']!r} is not supported (MCAP chunk compression is)"
        )
    names = info.get("relative_file_paths")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise BagReadError(f"{path}: relative_file_paths is not a list of file names")
    files = []
    for name in names:
        relative = PurePosixPath(name)
        if relative.is_absolute() or ".." in relative.parts or not relative.parts:
            raise BagReadError(f"{path}: file {name!r} does not lie in the bag folder")
        files.append(bag / relative)
    problems: list[str] = []
    total = info.get("message_count")
    if not _is_count(total):
        problems.append(f"message_count {total!r} is not a count")
        total = None
    entries = info.get("topics_with_message_count")
    topics: dict[str, TopicEntry] = {}
    if not isinstance(entries, list):
        problems.append("topics_with_message_count is not a list")
        entries = []
    for k, entry in enumerate(entries):
        topic, wrong = _topic_entry(entry)
        problems += [f"topic entry {k + 1}: {text}" for text in wrong]
        if topic is not None:
            topics[topic.name] = topic
    return BagMetadata(files, topics, total, problems)


def _topic_entry(entry: object) -> tuple[TopicEntry | None, list[str]]:
    """The entry (None without a usable name: it cannot be matched to a file), and what is malformed in it."""
    if not isinstance(entry, dict):
        return None, ["no topic_metadata"]
    meta = entry.get("topic_metadata")
    if not isinstance(meta, dict):
        return None, ["no topic_metadata"]
    name = meta.get("name")
    if not isinstance(name, str) or not TOPIC_NAME.fullmatch(name):
        return None, [f"invalid topic name {name!r}"]
    problems = []
    msgtype = meta.get("type")
    if not (isinstance(msgtype, str) and TYPE_NAME.fullmatch(msgtype)):
        problems.append(f"{name}: invalid type {msgtype!r}")
        msgtype = None
    count = entry.get("message_count")
    if not _is_count(count):
        problems.append(f"{name}: message_count {count!r} is not a count")
        count = None
    return TopicEntry(name, msgtype, count, parse_qos(meta.get("offered_qos_profiles"))), problems


def _is_count(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


_RELIABILITY = {"reliable": True, 1: True, "best_effort": False, 2: False}
_DURABILITY = {"transient_local": True, 1: True, "volatile": False, 2: False}
_HISTORY = {"keep_all": True, 2: True, "keep_last": False, 1: False}


def parse_qos(recorded: object) -> RecordedQos | None:
    """The first recorded QoS profile (a YAML string, as in metadata up to version 8, or a list), None if unusable.

    Names as version 9 writes them, or the enum numbers of earlier versions;
    a value that is neither (system default, unknown) keeps the default.
    """
    if isinstance(recorded, str):
        try:
            recorded = yaml.safe_load(recorded)
        except (yaml.YAMLError, RecursionError):
            return None
    if not isinstance(recorded, list) or not recorded or not isinstance(recorded[0], dict):
        return None
    profile = recorded[0]
    default = RecordedQos()
    depth = profile.get("depth")
    return RecordedQos(
        reliable=_lookup(_RELIABILITY, profile.get("reliability"), default.reliable),
        transient_local=_lookup(_DURABILITY, profile.get("durability"), default.transient_local),
        keep_all=_lookup(_HISTORY, profile.get("history"), default.keep_all),
        depth=depth if _is_count(depth) and 0 < depth < 1 << 31 else default.depth,
    )


def _lookup(table: dict, value: object, default: bool) -> bool:
    try:
        return table.get(value, default)
    except TypeError:  # an unhashable value (a list, a mapping)
        return default


#: rosbag2's metadata version of these bags (Jazzy writes 9).
METADATA_VERSION = 9


class _YamlDumper(yaml.SafeDumper):
    """Plain YAML: every value written out where it is used (no anchors and aliases for repeated values)."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def plain_yaml(data: object) -> str:
    """``data`` as block YAML without aliases and without line folding, as rosbag2 writes its metadata."""
    return yaml.dump(data, Dumper=_YamlDumper, default_flow_style=False, width=1000)


def bag_information(file_name: str, topics: list[dict], counts: dict[int, int], start: int, end: int) -> dict:
    """``metadata.yaml`` of one MCAP file ``file_name``: ``topics`` by channel id - 1, ``counts`` by channel id,
    ``start`` and ``end`` the first and last log time (ns)."""
    duration = {"nanoseconds": end - start}
    count = sum(counts.values())
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [file_name],
            "duration": duration,
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": topic, "message_count": counts[k + 1]} for k, topic in enumerate(topics)
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": duration,
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": "jazzy",
        }
    }
