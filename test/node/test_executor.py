"""node/executor.py: the executor that keeps its wait set serves what rclpy's serves and stops as it does.

Each behaviour is checked on rclpy's SingleThreadedExecutor too: what is asserted is rclpy's behaviour.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import rclpy
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from _node_probe import parameter_answer, ros_env
from _paths import PROJECT_ROOT
from _waiting import Lines, wait_until
from mapval_ros.node import executor as node_executor_module
from mapval_ros.node.executor import KeptWaitSetExecutor, node_executor
from mapval_ros.node.teardown import shut_down

EXECUTORS = pytest.mark.parametrize("kind", [KeptWaitSetExecutor, SingleThreadedExecutor], ids=["kept", "rclpy"])


class Spinner:
    """An executor spinning one node on a thread of its own; ``outcome`` is what ``spin`` ended with."""

    def __init__(self, executor: Executor, node: Node) -> None:
        self.executor, self.outcome, self.ended = executor, None, threading.Event()
        executor.add_node(node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
            self.outcome = "returned"
        except BaseException as exc:  # noqa: BLE001 - what spin raised is what the test looks at
            self.outcome = exc
        self.ended.set()

    def stop(self) -> None:
        self.executor.shutdown(timeout_sec=0)
        self._thread.join(timeout=30)


@contextmanager
def spun(kind: type[Executor], name: str) -> Iterator[tuple[Node, Spinner, Context]]:
    """A node of its own context spun by a ``kind`` executor; stopped and left afterwards."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    spinner = Spinner(kind(context=context), node)
    try:
        yield node, spinner, context
    finally:
        spinner.stop()
        shut_down(node, context=context)


@EXECUTORS
def test_entities_added_after_the_first_wake_are_served_timers_and_subscriptions_alike(kind: type[Executor]) -> None:
    with spun(kind, "executor_late_entities") as (node, _, _):
        ticks, later_ticks, received = [], [], []
        node.create_timer(0.01, lambda: ticks.append(1))
        wait_until(lambda: ticks, "the first timer")
        node.create_timer(0.01, lambda: later_ticks.append(1))
        node.create_subscription(String, "late", received.append, 10)
        publisher = node.create_publisher(String, "late", 10)
        wait_until(lambda: publisher.publish(String(data="hello")) or received, "the late subscription's message")
        wait_until(lambda: later_ticks, "the late timer")
        assert received[0].data == "hello"
        count = len(ticks)
        wait_until(lambda: len(ticks) > count, "the first timer, still firing")


@EXECUTORS
def test_a_destroyed_subscription_is_let_go_and_the_rest_still_served(kind: type[Executor]) -> None:
    with spun(kind, "executor_destroyed") as (node, _, _):
        ticks: list[int] = []
        subscription = node.create_subscription(String, "gone", lambda _: None, 10)
        node.create_timer(0.01, lambda: ticks.append(1))
        wait_until(lambda: ticks, "the timer")
        assert node.destroy_subscription(subscription)
        count = len(ticks)
        wait_until(lambda: len(ticks) > count + 2, "the timer after the subscription went")


@EXECUTORS
def test_the_parameter_services_and_a_qos_event_are_served(kind: type[Executor]) -> None:
    with spun(kind, "executor_services") as (node, _, context):
        node.declare_parameter("answer", 1)
        incompatible: list[object] = []
        events = SubscriptionEventCallbacks(incompatible_qos=incompatible.append)
        node.create_subscription(String, "strict", lambda _: None, QoSProfile(depth=5), event_callbacks=events)
        offered: list[object] = []
        node.create_publisher(
            String,
            "loose",
            QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT),
            event_callbacks=PublisherEventCallbacks(incompatible_qos=offered.append),
        )
        caller = rclpy.create_node("executor_services_caller", context=context)
        caller_spinner = Spinner(SingleThreadedExecutor(context=context), caller)
        try:
            best_effort = caller.create_publisher(
                String, "strict", QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
            )
            caller.create_subscription(String, "loose", lambda _: None, QoSProfile(depth=5))
            answer = parameter_answer(
                AsyncParameterClient(caller, node.get_name()),
                lambda client: client.set_parameters([Parameter("answer", value=42)]),
                "set_parameters' answer",
                lambda condition, timeout, what: wait_until(condition, what, timeout),
            )
            assert answer.results[0].successful and node.get_parameter("answer").value == 42
            wait_until(lambda: incompatible and offered, "the incompatible QoS events, subscription's and publisher's")
            assert best_effort.get_subscription_count() == 0
        finally:
            caller_spinner.stop()
            caller.destroy_node()


@EXECUTORS
def test_coroutine_callbacks_and_tasks_run(kind: type[Executor]) -> None:
    with spun(kind, "executor_coroutines") as (node, spinner, _):
        ran: list[str] = []

        async def tick() -> None:
            ran.append("timer")

        node.create_timer(0.01, tick)
        task = spinner.executor.create_task(lambda: ran.append("task") or "done")
        wait_until(lambda: "timer" in ran and task.done(), "the coroutine timer and the task")
        assert task.result() == "done"


@EXECUTORS
def test_a_callbacks_exception_leaves_spin(kind: type[Executor]) -> None:
    with spun(kind, "executor_raises") as (node, spinner, _):

        def fail() -> None:
            raise ValueError("from the callback")

        node.create_timer(0.01, fail)
        wait_until(spinner.ended.is_set, "spin to end")
        assert isinstance(spinner.outcome, ValueError)


@EXECUTORS
def test_shutdown_ends_spin_and_so_does_the_contexts(kind: type[Executor]) -> None:
    with spun(kind, "executor_shutdown") as (node, spinner, _):
        ticks: list[int] = []
        node.create_timer(0.01, lambda: ticks.append(1))
        wait_until(lambda: ticks, "the timer")
        spinner.executor.shutdown(timeout_sec=0)
        wait_until(spinner.ended.is_set, "spin to end after shutdown()")
        assert spinner.outcome == "returned"
    with spun(kind, "executor_context_shutdown") as (node, spinner, context):
        ticks = []
        node.create_timer(0.01, lambda: ticks.append(1))
        wait_until(lambda: ticks, "the timer")
        context.shutdown()
        wait_until(spinner.ended.is_set, "spin to end after the context's shutdown")
        # rclpy's spin returns if it sees the shutdown between two wakes and raises if during a wait
        assert spinner.outcome == "returned" or isinstance(spinner.outcome, ExternalShutdownException)


SPIN = """
import sys
import rclpy
from mapval_ros.node.executor import node_executor
from mapval_ros.node.teardown import spin

rclpy.init()
node = rclpy.create_node("executor_signals")
node.create_timer(0.01, lambda: print("tick", flush=True))
spin(node, node_executor(node))
print("left", rclpy.ok(), flush=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_and_sigterm_end_spin_and_rclpy(sig: signal.Signals) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", SPIN], stdout=subprocess.PIPE, text=True, env=ros_env(), cwd=PROJECT_ROOT
    )
    lines = Lines(proc.stdout)
    lines.take("tick")
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == 0
    lines.take("left False")


def test_an_rclpy_without_the_private_api_gets_rclpys_executor_and_a_warning(
    monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("executor_fallback", context=context)
    try:
        assert type(node_executor(node)) is KeptWaitSetExecutor
        api = dict(node_executor_module.PRIVATE_API)
        api["_rclpy.WaitSet"] = (api["_rclpy.WaitSet"][0], ("add_everything",))
        monkeypatch.setattr(node_executor_module, "PRIVATE_API", api)
        assert type(node_executor(node)) is SingleThreadedExecutor
        _, err = capfd.readouterr()
        assert err.count("this rclpy lacks") == 1 and "_rclpy.WaitSet.add_everything" in err, err
    finally:
        shut_down(node, context=context)
