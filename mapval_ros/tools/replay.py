"""``mapval replay``: play a rosbag2 bag into ROS 2 with rclpy, without ``ros2 bag play``.

The bag is read by :class:`mapval_ros.bag.reader.BagReader` (ROS-free, and
trusting nothing in the files: a damaged chunk is skipped and counted, any
other fault is one line). Each message is published as the raw CDR bytes
stored in the bag (``Publisher.publish(bytes)``, rclpy's ``publish_raw``):
nothing is deserialised, so a 6 MB image costs one copy, whatever its type. A
publisher still needs the message class, for the type support that names the
type on the wire; it is imported from the installed message packages, and a
topic whose type is not installed (here: ``tf2_msgs``) is skipped with a warning.
What is wrong with a bag is said in at most two warnings: one at the start
(skipped topics, metadata that contradicts the files), one at the end (damaged chunks).

Timing is the bag's: a message of bag time t goes out at wall time
``start + (t − t0) / rate``, t0 the first message played. Like ``ros2 bag play`` it does not wait for
subscribers unless asked: ``wait_for_subscribers`` = N waits (up to a timeout)
until every publisher has N matched subscriptions, so a test or a demo loses
nothing at the start; at the end it waits (bounded) until reliable
subscribers have acknowledged everything before it leaves.

QoS: each topic is offered with the profile recorded in the bag (so
``/tf_static`` stays transient local); ``qos`` overrides the reliability.
rclpy is imported when playing starts, so the ``mapval`` command works without it.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..bag.metadata import RecordedQos
from ..bag.reader import BagReader, Connection
from ..errors import MapvalError
from ..node.teardown import shut_down
from ..node.transport import use_shipped_profile
from ..progress import Progress
from ..runtime.settings import RELIABILITIES

if TYPE_CHECKING:  # rclpy is imported when playing starts (the module doc)
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

#: How often /clock is published while waiting for the next message (ros2 bag play's default is 40 Hz).
CLOCK_HZ = 40.0
#: Upper bound on waiting for acknowledgements after the last message.
ACK_TIMEOUT_S = 5.0


class ReplayError(MapvalError):
    """A bag that cannot be played as asked: unreadable, unknown topic, bad option, no subscribers in time."""


@dataclass(frozen=True)
class ReplayOptions:
    bag: Path
    rate: float = 1.0
    loop: bool = False
    topics: Sequence[str] | None = None
    remap: dict[str, str] = field(default_factory=dict)
    clock: bool = False
    start_offset: float = 0.0
    qos: str | None = None
    wait_for_subscribers: int = 0
    wait_timeout: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ReplayError(f"--rate must be a positive factor, got {self.rate}")
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ReplayError(f"--start-offset must be ≥ 0 seconds, got {self.start_offset}")
        if self.qos is not None and self.qos not in RELIABILITIES:
            raise ReplayError(f"--qos must be one of {', '.join(RELIABILITIES)}")
        if self.wait_for_subscribers < 0 or not self.wait_timeout > 0:
            raise ReplayError("--wait-for-subscribers must be ≥ 0 and --wait-timeout > 0")


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``OLD:=NEW`` pairs (ROS remapping syntax) as a dict."""
    remap = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not old.startswith("/") or not new.startswith("/"):
            raise ReplayError(f"--remap expects /OLD:=/NEW, got {item!r}")
        remap[old] = new
    return remap


def message_class(msgtype: str) -> type | None:
    """The installed Python class of ``pkg/msg/Name``, or None when the package is not installed."""
    package, _, name = msgtype.rpartition("/")
    try:
        module = importlib.import_module(package.replace("/", "."))
    except ImportError:
        return None
    return getattr(module, name, None)


def _qos_profile(recorded: RecordedQos, override: str | None) -> QoSProfile:
    """The rclpy QoS profile of a recorded topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profile = QoSProfile(
        history=HistoryPolicy.KEEP_ALL if recorded.keep_all else HistoryPolicy.KEEP_LAST,
        depth=recorded.depth,
        reliability=ReliabilityPolicy.RELIABLE if recorded.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if recorded.transient_local else DurabilityPolicy.VOLATILE,
    )
    if override == "reliable":
        profile.reliability = ReliabilityPolicy.RELIABLE
    elif override == "best_effort":
        profile.reliability = ReliabilityPolicy.BEST_EFFORT
    return profile


@dataclass
class ReplayReport:
    published: dict[str, int] = field(default_factory=dict)
    skipped_topics: dict[str, str] = field(default_factory=dict)
    loops: int = 0


def replay(
    options: ReplayOptions, warn: Callable[[str], None] = lambda text: None, progress: bool = True
) -> ReplayReport:
    """Play ``options.bag``; returns what was published. Ctrl-C stops it cleanly (KeyboardInterrupt propagates)."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions

    reader = BagReader(options.bag)
    connections = _select(reader, options)
    report = ReplayReport()
    use_shipped_profile()  # a sender of images needs the big segment, for its small messages too
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node("mapval_replay")
        publishers = {}
        for conn in connections:
            cls = message_class(conn.msgtype)
            if cls is None:
                report.skipped_topics[conn.topic] = f"type {conn.msgtype} is not installed"
                continue
            topic = options.remap.get(conn.topic, conn.topic)
            key = (topic, conn.msgtype)
            if key not in publishers:
                publishers[key] = node.create_publisher(cls, topic, _qos_profile(conn.qos, options.qos))
            report.published.setdefault(topic, 0)
        notes = [f"skipping {topic} (message {reason})" for topic, reason in report.skipped_topics.items()]
        if reader.disagreements:
            notes.append(
                f"metadata.yaml disagrees with the MCAP files, which are played as they are: {reader.disagreements}"
            )
        if notes:
            warn("; ".join(notes))
        playable = [c for c in connections if c.topic not in report.skipped_topics]
        if not playable:
            raise ReplayError(f"nothing to play in {options.bag}: {report.skipped_topics}")
        route = {
            c: (publishers[(options.remap.get(c.topic, c.topic), c.msgtype)], options.remap.get(c.topic, c.topic))
            for c in playable
        }
        clock = _clock_publisher(node) if options.clock else None
        if options.wait_for_subscribers:
            _wait_for_subscribers(list(publishers.items()), options)
        start_ns = reader.start_time + round(options.start_offset * 1e9)
        total = sum(reader.message_counts[c] for c in playable) if reader.message_counts is not None else None
        try:
            while True:
                _play_once(reader, playable, route, start_ns, options, clock, report, total if progress else None)
                report.loops += 1
                if not options.loop:
                    break
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        finally:
            damage = reader.damage
            if damage.chunks:
                warn(
                    f"skipped {damage.chunks} damaged chunk(s) of {options.bag}"
                    + (f" ({', '.join(sorted(damage.topics))})" if damage.topics else "")
                    + f": their messages were not published; the first: {damage.first_reason}"
                )
        return report
    finally:
        shut_down(node)


def _select(reader: BagReader, options: ReplayOptions) -> list[Connection]:
    connections = list(reader.connections)
    if options.topics:
        present = {c.topic for c in connections}
        unknown = [t for t in options.topics if t not in present]
        if unknown:
            raise ReplayError(
                f"topic(s) {', '.join(unknown)} not in {options.bag} (present: {', '.join(sorted(present))})"
            )
        connections = [c for c in connections if c.topic in options.topics]
    return connections


def _clock_publisher(node: Node) -> Callable[[int], None]:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    # Reliable depth 1: compatible with rclpy's and rclcpp's best-effort /clock subscriptions alike.
    publisher = node.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))

    def publish(ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        publisher.publish(msg)

    return publish


def _wait_for_subscribers(publishers: list, options: ReplayOptions) -> None:
    """Until every publisher has ``wait_for_subscribers`` matched subscriptions, or the timeout."""
    deadline = time.monotonic() + options.wait_timeout
    while True:
        short = [topic for (topic, _), pub in publishers if pub.get_subscription_count() < options.wait_for_subscribers]
        if not short:
            return
        if time.monotonic() > deadline:
            raise ReplayError(
                f"no {options.wait_for_subscribers} subscriber(s) within {options.wait_timeout:g} s "
                f"on {', '.join(short)}"
            )
        time.sleep(0.02)


def _play_once(
    reader: BagReader,
    connections: list[Connection],
    route: dict,
    start_ns: int,
    options: ReplayOptions,
    clock: Callable[[int], None] | None,
    report: ReplayReport,
    total: int | None,
) -> None:
    bar = Progress(total, label=f"replay {options.bag.name}", unit="msgs") if total is not None else None
    wall0 = time.monotonic()
    # Wall time wall0 is the first message's bag time, not the start time: a damaged summary's start time
    # long before the messages would otherwise be waited for.
    anchor = None
    try:
        for conn, ns, data in reader.messages(connections, start_ns):
            if anchor is None:
                anchor = ns
            due = wall0 + (ns - anchor) / 1e9 / options.rate
            while True:
                now = time.monotonic()
                if now >= due:
                    break
                if clock is not None:
                    clock(anchor + round((now - wall0) * options.rate * 1e9))
                    time.sleep(min(due - now, 1.0 / CLOCK_HZ))
                else:
                    time.sleep(due - now)
            if clock is not None:
                clock(ns)
            publisher, topic = route[conn]
            publisher.publish(bytes(data))
            report.published[topic] += 1
            if bar:
                damaged = f", {reader.damage.chunks} damaged chunks skipped" if reader.damage.chunks else ""
                bar.update(note=f"t={(ns - anchor) / 1e9:.1f} s{damaged}")
    finally:
        if bar:
            bar.close()
