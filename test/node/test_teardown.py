"""node/teardown.py: a teardown that hangs holding the GIL still ends its process; a healthy one leaves no timer."""

from __future__ import annotations

import subprocess
import sys
import time

HANGS = """
import ctypes
import rclpy
from mapval_ros.node.teardown import shut_down

class StuckNode:
    def destroy_node(self):
        print("destroying", flush=True)
        ctypes.PyDLL(None).sleep(60)  # blocks holding the GIL, as rclpy does in Fast DDS's deadlock

rclpy.init()
shut_down(StuckNode(), timeout=1.0)
print("not reached", flush=True)
"""

HEALTHY = """
import time
import rclpy
from mapval_ros.node.teardown import shut_down

rclpy.init()
node = rclpy.create_node("teardown_probe")
deadline = time.monotonic() + 3.0  # far beyond a healthy teardown, on a busy machine too
shut_down(node, timeout=3.0)
assert not rclpy.ok()
# What is tested is that nothing happens when the deadline passes (the watchdog was cancelled): the one
# wait of the suite that is for time itself, as a timer that must not fire can only be seen not firing.
time.sleep(max(0.0, deadline + 0.5 - time.monotonic()))
print("still here", flush=True)
"""


def test_a_teardown_that_hangs_with_the_gil_held_ends_the_process_with_its_stack() -> None:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", HANGS], capture_output=True, text=True, timeout=30)
    elapsed = time.monotonic() - start
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == "destroying\n"
    assert "Timeout (0:00:01)!" in proc.stderr and "in destroy_node" in proc.stderr and "in shut_down" in proc.stderr
    assert elapsed < 20  # the timer fired, not the 60 s sleep's end


def test_a_healthy_teardown_shuts_rclpy_down_and_cancels_the_deadline() -> None:
    proc = subprocess.run([sys.executable, "-c", HEALTHY], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "still here\n"
