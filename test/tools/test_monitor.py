"""mapval monitor: the view's lines and screen, and the command against a real publisher in this process."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from mapval_ros.tools.monitor import DiagnosticsView


def array(level: bytes, message: str, ios: str = "0.95", sec: int = 7) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = Time(sec=sec, nanosec=0)
    msg.status = [
        DiagnosticStatus(
            level=level,
            name="mapval_validator: road validation",
            message=message,
            hardware_id="camera",
            values=[
                KeyValue(key="ios", value=ios),
                KeyValue(key="frames_dropped", value="0"),
                KeyValue(key="zeta", value="z"),
            ],
        ),
        DiagnosticStatus(level=DiagnosticStatus.OK, name="other: thing", message="fine"),
    ]
    return msg


def test_lines_only_on_change_and_prefix_filter() -> None:
    view = DiagnosticsView(prefix="mapval_validator", line_every_s=60)
    first = view.lines_due(view.update(array(DiagnosticStatus.OK, "IoS 0.950")))
    assert first == ["[OK   ] mapval_validator: road validation: IoS 0.950 | ios 0.95, dropped 0"]
    assert view.lines_due(view.update(array(DiagnosticStatus.OK, "IoS 0.950"))) == []
    raised = view.lines_due(view.update(array(DiagnosticStatus.WARN, "false-positive road: IoS 0.81 < 0.85", "0.81")))
    assert raised == [
        "[WARN ] mapval_validator: road validation: false-positive road: IoS 0.81 < 0.85 | ios 0.81, dropped 0"
    ]
    assert list(view.entries) == ["mapval_validator: road validation"]


def test_screen_has_level_colours_and_all_values() -> None:
    view = DiagnosticsView()
    view.update(array(DiagnosticStatus.ERROR, "no map: parameter map_file is empty"))
    screen = view.render(colour=True)
    assert "\033[1;31mERROR\033[0m mapval_validator: road validation  [camera]" in screen
    assert "no map: parameter map_file is empty" in screen
    assert "ios: 0.95" in screen and "zeta: z" in screen
    assert "\033[32mOK   \033[0m other: thing" in screen
    assert "\033[" not in view.render(colour=False)


def test_monitor_command_prints_plain_lines_from_a_live_topic(tmp_path) -> None:
    import rclpy

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", "monitor", "--once", "--duration", "30"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    rclpy.init()
    try:
        node = rclpy.create_node("monitor_probe")
        pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert pub.get_subscription_count() > 0, "monitor did not subscribe within 20 s"
        while proc.poll() is None and time.monotonic() < deadline:
            pub.publish(array(DiagnosticStatus.WARN, "false-positive road: IoS 0.81 < 0.85", "0.81"))
            rclpy.spin_once(node, timeout_sec=0.1)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        rclpy.try_shutdown()
    assert proc.returncode == 0, err
    assert "[WARN ] mapval_validator: road validation: false-positive road: IoS 0.81 < 0.85" in out
    assert "\033[" not in out
