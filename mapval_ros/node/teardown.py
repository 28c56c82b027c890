"""Leaving ROS 2 without hanging: rclpy's teardown under a deadline.

Fast DDS 2.14 (Jazzy's) can deadlock while it destroys a participant if a
remote participant removes its endpoints at that moment. Seen here: a replayer
whose subscriber left as the replay ended hung for good in ``destroy_node``,
1 run in 200 (gdb: the main thread in ``DomainParticipant::set_listener``,
waiting for a discovery callback that waits for a lock). rclpy holds the GIL
through that call, so no Python thread, timer or signal handler can step in.
faulthandler's watchdog is a C thread that needs no GIL: armed around the
teardown, it ends a process whose teardown has not finished within the
deadline, with exit status 1 and every thread's stack on stderr (which shows
where it hung), instead of leaving it hanging forever.

Our own processes also end in an order that avoids the race (the demo stops
its node and replayer before it leaves ROS itself); this is the bound for
whatever order a user's processes end in.
"""

from __future__ import annotations

import faulthandler
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.node import Node

#: Seconds a teardown may take before the process is ended (a healthy one takes milliseconds).
TEARDOWN_TIMEOUT_S = 10.0


def spin(node: Node, executor: Executor | None = None) -> None:
    """Spin ``node`` on ``executor`` (default: rclpy's SingleThreadedExecutor) until Ctrl-C or a shutdown, then leave
    ROS (:func:`shut_down`)."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    executor = SingleThreadedExecutor() if executor is None else executor
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        shut_down(node)


def shut_down(*nodes: Node | None, context: Context | None = None, timeout: float = TEARDOWN_TIMEOUT_S) -> None:
    """Destroy ``nodes`` and shut down their rclpy ``context`` (default: the global one), or end the process.

    A node that is None (its creation failed or never came) is skipped.
    Process-wide: it ends the whole process if the teardown hangs, and it
    replaces any other ``faulthandler.dump_traceback_later`` timer.
    """
    import rclpy

    faulthandler.dump_traceback_later(timeout, exit=True)
    try:
        for node in nodes:
            if node is not None:
                node.destroy_node()
        rclpy.try_shutdown(context=context)
    finally:
        faulthandler.cancel_dump_traceback_later()
