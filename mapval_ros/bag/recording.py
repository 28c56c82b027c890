"""Any recorded bag, read message by message: rosbag2 (MCAP or SQLite3) and ROS 1, whole or cut short (no ROS).

Users' recordings come in three containers. Each is read the way that trusts it least:

- **rosbag2 MCAP** (a folder with ``metadata.yaml``, a folder of ``.mcap`` files without
  it, or one ``.mcap`` file): by :class:`~mapval_ros.bag.reader.BagReader`, which checks every
  chunk's CRC and skips (and counts) damaged chunks; a file without its summary or
  footer (the recorder died) gets its summary rebuilt from the records that were written
  (:mod:`.salvage`). Messages are deserialised with the Jazzy type store.
- **rosbag2 SQLite3** (``.db3``): by rosbags' ``AnyReader`` when ``metadata.yaml`` is there,
  else (a recorder that died writes none) straight from the database's ``messages`` table.
- **ROS 1** (``.bag``): by ``AnyReader`` with the bag's own message definitions (ROS 1's
  ``CameraInfo`` has ``K``, its headers ``seq``): :func:`camera_info_of` reads either.

What could not be read is one line in :attr:`Recording.loss` ("" when nothing was lost).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .messages import TYPESTORE
from .metadata import BagReadError
from .reader import BagReader, McapFile, read_summary
from .salvage import rebuild_summary

#: A rosbag2 SQLite3 database's messages in log-time order, with their topics.
_SQLITE_MESSAGES = (
    "SELECT topics.name, topics.type, messages.timestamp, messages.data FROM messages "
    "JOIN topics ON messages.topic_id = topics.id ORDER BY messages.timestamp, messages.id"
)
#: The file endings of the three containers.
CONTAINERS = {".mcap": "mcap", ".db3": "sqlite3", ".bag": "ros1"}


@dataclass
class CameraInfoView:
    """The fields of a ``sensor_msgs/CameraInfo`` the runtime reads, from ROS 2 (``k``) or ROS 1 (``K``)."""

    k: Sequence[float]
    width: int
    height: int


def camera_info_of(msg: Any) -> CameraInfoView:
    k = msg.k if hasattr(msg, "k") else msg.K
    return CameraInfoView(tuple(float(v) for v in k), int(msg.width), int(msg.height))


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a bag: a rosbag2 folder (``metadata.yaml`` or container files) or a container file."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file() or any(p.suffix in (".mcap", ".db3") for p in path.iterdir())
    return path.suffix in CONTAINERS and path.is_file()


def _files(path: Path) -> tuple[str, list[Path]]:
    """The container kind and the files of the bag at ``path``."""
    files = sorted(p for p in path.iterdir() if p.suffix in CONTAINERS) if path.is_dir() else [path]
    kinds = {CONTAINERS.get(p.suffix) for p in files}
    if not files or None in kinds:
        raise BagReadError(f"{path}: no .mcap, .db3 or .bag file (not a bag)")
    if len(kinds) > 1:
        raise BagReadError(f"{path}: holds files of several containers ({', '.join(sorted(map(str, kinds)))})")
    return kinds.pop() or "", files


class Recording:
    """One bag: its topics (name → message type) and its messages, read lazily; what was lost, in one line."""

    def __init__(self, path: Path) -> None:
        if not path.exists():
            raise BagReadError(f"{path}: no such file or folder")
        self.path = path
        self.name = path.stem if path.is_file() else path.name
        self.kind, self._files = _files(path)
        self._losses: list[str] = []
        self._undecodable = 0
        self._mcap: BagReader | None = None
        if self.kind == "mcap":
            self._mcap = BagReader(path, [self._mcap_file(file) for file in self._files])
            self.topics = {c.topic: c.msgtype for c in self._mcap.connections}
        elif self.kind == "sqlite3" and not (path / "metadata.yaml").is_file():
            self._losses.append("no metadata.yaml (read from the database alone)")
            self.topics = dict(self._sqlite_topics())
        else:
            with self._any_reader() as reader:
                self.topics = {c.topic: c.msgtype for c in reader.connections}

    @property
    def loss(self) -> str:
        """What could not be read, in one line ("" when the bag was read whole)."""
        losses = list(self._losses)
        if self._mcap is not None and self._mcap.damage.chunks:
            damage = self._mcap.damage
            losses.append(f"{damage.chunks} damaged chunk(s) skipped ({damage.first_reason})")
        return "; ".join(losses)

    def _mcap_file(self, file: Path) -> McapFile:
        try:
            return read_summary(file)
        except BagReadError as exc:
            if "no MCAP footer" not in str(exc) and "has no summary" not in str(exc):
                raise
        salvaged = rebuild_summary(file)
        cut = f", the last {salvaged.lost_bytes} bytes (a record cut off) unreadable" if salvaged.lost_bytes else ""
        self._losses.append(f"{file.name} has no summary (cut short): {salvaged.chunks} chunks read{cut}")
        return salvaged.file

    @contextmanager
    def _any_reader(self) -> Iterator[Any]:
        """rosbags' ``AnyReader``, open; the bag's own definitions decode its messages (else the distribution's)."""
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        store = TYPESTORE if self.kind != "ros1" else get_typestore(Stores.ROS1_NOETIC)
        try:
            reader = AnyReader([self.path] if self.kind == "sqlite3" else self._files, default_typestore=store)
            reader.open()
        except (AnyReaderError, OSError, ValueError) as exc:
            raise BagReadError(f"{self.path}: cannot be read as a {self.kind} bag: {exc}") from None
        try:
            yield reader
        finally:
            reader.close()

    def _sqlite_topics(self) -> list[tuple[str, str]]:
        rows: list[tuple[str, str]] = []
        for file in self._files:
            with closing(_open_db(file)) as db:
                rows += db.execute("SELECT name, type FROM topics").fetchall()
        return rows

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time in ns, deserialised message) of every readable message on ``topics``, in log-time order.

        A message that does not deserialise is skipped and counted (in :attr:`loss`), as the node drops a
        malformed message and goes on."""
        try:
            for topic, log_time, msg in self._decoded(topics):
                if msg is not None:
                    yield topic, log_time, msg
        except BagReadError:
            raise
        except Exception as exc:  # noqa: BLE001 - rosbags and sqlite3 on files that are not what they claim
            raise BagReadError(f"{self.path}: reading stopped: {type(exc).__name__}: {exc}") from None
        if self._undecodable:
            self._losses.append(f"{self._undecodable} message(s) that do not deserialise skipped")

    def _decoded(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        """The messages on ``topics``, each deserialised or None."""
        if self._mcap is not None:
            connections = [c for c in self._mcap.connections if c.topic in topics]
            for connection, log_time, data in self._mcap.messages(connections, 0):
                yield (
                    connection.topic,
                    log_time,
                    self._decode(TYPESTORE.deserialize_cdr, bytes(data), connection.msgtype),
                )
        elif self.kind == "sqlite3" and not (self.path / "metadata.yaml").is_file():
            for file in self._files:
                with closing(_open_db(file)) as db:
                    for name, msgtype, log_time, data in db.execute(_SQLITE_MESSAGES):
                        if name in topics:
                            yield name, int(log_time), self._decode(TYPESTORE.deserialize_cdr, bytes(data), msgtype)
        else:
            with self._any_reader() as reader:
                wanted = [c for c in reader.connections if c.topic in topics]
                for connection, log_time, data in reader.messages(wanted):
                    yield connection.topic, log_time, self._decode(reader.deserialize, data, connection.msgtype)

    def _decode(self, deserialize: Callable[[bytes, str], Any], data: bytes, msgtype: str) -> Any:
        try:
            return deserialize(data, msgtype)
        except Exception:  # noqa: BLE001 - the CDR and ROS 1 decoders on bytes that are not the type they claim
            self._undecodable += 1
            return None


def _open_db(file: Path) -> sqlite3.Connection:
    try:
        return sqlite3.connect(f"file:{file}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise BagReadError(f"{file}: not a readable SQLite3 database: {exc}") from None
