"""A live terminal view of ``/diagnostics`` (``ros2 topic echo`` and rqt are not available here).

:class:`DiagnosticsView` keeps the newest status of every name and renders it;
it only reads message attributes, so it is tested without ROS. On a terminal
the view redraws in place (at most 5 times a second) with the level in colour;
anywhere else (a pipe, a log, CI) it prints one plain line per status whenever
its level or message changes, and at most every ``line_every_s`` seconds
otherwise, so logs stay readable.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING

from ..runtime.alarms import Level
from ..runtime.frame import METRIC_KEYS

if TYPE_CHECKING:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

#: ANSI SGR colours per level: green, yellow, red, grey.
_COLOURS = {Level.OK: "\033[32m", Level.WARN: "\033[33m", Level.ERROR: "\033[1;31m", Level.STALE: "\033[90m"}
_RESET = "\033[0m"
#: Keys shown first, in this order, when a status has them.
_PRIMARY = METRIC_KEYS + (
    "pose_age_s",
    "processing_ms",
    "latency_ms",
    "frames_validated",
    "frames_dropped",
    "alarms_raised",
)
_SHORT = {
    "fp_area_m2": "fp m²",
    "fn_area_m2": "fn m²",
    "visible_area_m2": "visible m²",
    "pose_age_s": "pose age s",
    "processing_ms": "proc ms",
    "latency_ms": "latency ms",
    "frames_validated": "validated",
    "frames_dropped": "dropped",
    "alarms_raised": "alarms",
}


def level_of(value: bytes | int) -> Level:
    number = value[0] if isinstance(value, (bytes, bytearray)) else int(value)
    return Level(number) if 0 <= number <= 3 else Level.ERROR


@dataclass
class StatusEntry:
    name: str
    level: Level
    message: str
    hardware_id: str
    values: dict[str, str]
    stamp: float
    received: float


@dataclass
class DiagnosticsView:
    """Newest status per name, plus counts; ``prefix`` keeps only statuses whose name starts with it."""

    topic: str = "/diagnostics"
    prefix: str = ""
    line_every_s: float = 2.0
    entries: dict[str, StatusEntry] = field(default_factory=dict)
    arrays: int = 0
    started: float = field(default_factory=time.monotonic)
    _last_line: dict[str, tuple[Level, str, float]] = field(default_factory=dict)

    def update(self, array: DiagnosticArray) -> list[StatusEntry]:
        """Take one ``DiagnosticArray``; returns the entries it changed."""
        self.arrays += 1
        now = time.monotonic()
        stamp = array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec
        changed = []
        for status in array.status:
            if self.prefix and not status.name.startswith(self.prefix):
                continue
            entry = StatusEntry(
                status.name,
                level_of(status.level),
                status.message,
                status.hardware_id,
                {kv.key: kv.value for kv in status.values},
                stamp,
                now,
            )
            self.entries[entry.name] = entry
            changed.append(entry)
        return changed

    def rate_hz(self) -> float:
        elapsed = time.monotonic() - self.started
        return self.arrays / elapsed if elapsed > 0 else 0.0

    # -- plain lines (non-TTY) -------------------------------------------------------------------
    def line(self, entry: StatusEntry) -> str:
        shown = [f"{_SHORT.get(k, k)} {entry.values[k]}" for k in _PRIMARY if k in entry.values]
        details = f" | {', '.join(shown)}" if shown else ""
        return f"[{entry.level.name:5}] {entry.name}: {entry.message}{details}"

    def lines_due(self, entries: list[StatusEntry]) -> list[str]:
        """Plain lines for the entries whose level or message changed, or that were last printed long ago."""
        out = []
        for entry in entries:
            last = self._last_line.get(entry.name)
            if (
                last is None
                or last[0] != entry.level
                or last[1] != entry.message
                or entry.received - last[2] >= self.line_every_s
            ):
                self._last_line[entry.name] = (entry.level, entry.message, entry.received)
                out.append(self.line(entry))
        return out

    # -- full screen (TTY) -----------------------------------------------------------------------
    def render(self, colour: bool = True, width: int = 100) -> str:
        now = time.monotonic()
        head = f"mapval monitor  {self.topic}  {self.arrays} arrays  {self.rate_hz():.1f} Hz  (Ctrl-C to quit)"
        rows = [head, "=" * min(width, len(head))]
        if not self.entries:
            rows.append(f"waiting for diagnostics on {self.topic} ...")
        for entry in sorted(self.entries.values(), key=lambda e: e.name):
            tag = f"{entry.level.name:5}"
            if colour:
                tag = f"{_COLOURS[entry.level]}{tag}{_RESET}"
            age = now - entry.received
            rows.append(f"{tag} {entry.name}  [{entry.hardware_id or '-'}]  ({age:.1f} s ago)")
            rows.append(f"      {entry.message}"[:width])
            keys = [k for k in _PRIMARY if k in entry.values] + sorted(k for k in entry.values if k not in _PRIMARY)
            cells = [f"{_SHORT.get(k, k)}: {entry.values[k]}" for k in keys]
            column = max((len(c) for c in cells), default=0) + 2
            per_row = max(1, (width - 6) // max(column, 1))
            for i in range(0, len(cells), per_row):
                rows.append("      " + "".join(c.ljust(column) for c in cells[i : i + per_row]).rstrip())
            rows.append("")
        return "\n".join(rows)


def run_monitor(
    node: Node,
    topic: str = "/diagnostics",
    prefix: str = "",
    duration: float = math.inf,
    once: bool = False,
    stream: IO[str] | None = None,
    on_array: Callable[[DiagnosticArray], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> DiagnosticsView:
    """Subscribe to ``topic`` and show it until ``duration`` s, the first array (``once``), ``stop()`` or Ctrl-C.

    ``node`` is the caller's node to subscribe with and spin (the demo adds its own subscriptions
    to it); the caller destroys it. ``on_array`` sees every received array (the demo uses it for
    its summary).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile

    stream = stream if stream is not None else sys.stdout
    tty = bool(getattr(stream, "isatty", lambda: False)())
    view = DiagnosticsView(topic=topic, prefix=prefix)
    received: list = []

    def on_message(msg: DiagnosticArray) -> None:
        received.append(msg)

    subscription = node.create_subscription(DiagnosticArray, topic, on_message, QoSProfile(depth=100))
    deadline = time.monotonic() + duration
    last_draw = 0.0
    try:
        while time.monotonic() < deadline and not (stop and stop()) and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            while received:
                msg = received.pop(0)
                changed = view.update(msg)
                if on_array is not None:
                    on_array(msg)
                if not tty:
                    for text in view.lines_due(changed):
                        print(text, file=stream, flush=True)
            if tty and time.monotonic() - last_draw >= 0.2:
                last_draw = time.monotonic()
                stream.write("\033[H\033[2J" + view.render(colour=True) + "\n")
                stream.flush()
            if once and view.arrays:
                break
    finally:
        node.destroy_subscription(subscription)
    return view


def monitor(topic: str, prefix: str, duration: float, once: bool) -> DiagnosticsView:
    """``mapval monitor``: rclpy started, a node of its own watching ``topic`` (:func:`run_monitor`), all shut down."""
    import rclpy

    from ..node.teardown import shut_down

    rclpy.init()
    node = None
    try:
        node = rclpy.create_node("mapval_monitor")
        return run_monitor(node, topic, prefix, duration, once)
    finally:
        shut_down(node)
