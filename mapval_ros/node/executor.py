"""The node's executor: rclpy's SingleThreadedExecutor whose ``spin`` keeps its wait set between wakes.

rclpy 7's executor builds every wake anew in Python (``Executor._wait_for_ready_callbacks``): it filters
each entity of each node, enters each handle, makes an rcl wait set, and wraps each callback in a Task
and a coroutine. With the validator's entities (five subscriptions, four publishers, their QoS event
handlers, the parameter services, a timer) that is about 500 µs CPU a wake (``bench/executor_bench.py``),
and a frame takes four wakes. :meth:`KeptWaitSetExecutor.spin` prepares the entities once and prepares
them again only when rclpy says something changed: rclpy triggers an executor's guard condition whenever
one of its nodes gains or loses an entity, a node is added or removed, a task is created, and when the
executor or the context shuts down. Between two such triggers a wake re-adds the prepared handles to
the one wait set (rcl empties the slots of what was not ready; a QoS event handler's event goes in
directly, at the index it had when prepared), waits, and runs what is ready, in the order rclpy's takes
it for one node: QoS events and other waitables, timers, subscriptions, guard conditions, clients,
services. The handles stay entered (in use) while they are waited on, as rclpy's executor holds them
during its wait, so an entity destroyed meanwhile is freed at the next rebuild.

Callbacks that are plain functions (all of the node's, and the parameter services') are called
directly; a coroutine callback, a waitable, a client's response and a guard condition's callback go
through rclpy's own handler (``Executor._make_handler``), and tasks (``create_task``, a future's done
callbacks) run at each wake as rclpy's executor runs them; a callback's exception leaves ``spin`` as
there. ``spin`` ends as rclpy's does: it returns after :meth:`shutdown`, raises
``ExternalShutdownException`` when the context is shut down, and KeyboardInterrupt comes through.
Callback groups are not consulted: one thread runs one callback at a time, which every group allows.
``spin_once`` and ``spin_until_future_complete`` are rclpy's, unchanged.

This uses rclpy's private API (written against rclpy 7.1, ROS 2 Jazzy): the pybind11 ``WaitSet``, the
entities' handles, the executor's ``_guard``, ``_sigint_gc``, ``_tasks`` and ``_make_handler``/``_take_*``
(:data:`PRIVATE_API`), and an EventHandler's ``_EventHandler__event`` and ``_event_index`` (without
them a waitable is added through its own methods, as rclpy does). :func:`node_executor` checks the names
first and, on an rclpy without them, logs a warning and gives rclpy's SingleThreadedExecutor: a node
that runs as before, only with a rebuild's CPU per wake, rather than one that does not start. The check
sees a name renamed or gone, not a meaning changed: test/node/test_executor.py runs each behaviour on
both executors.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities

#: The private names this module relies on, by owner; :func:`missing_api` checks them.
PRIVATE_API: dict[str, tuple[object, tuple[str, ...]]] = {
    "_rclpy.WaitSet": (
        _rclpy.WaitSet,
        ("clear_entities", "add_subscription", "add_timer", "add_service", "add_client", "add_guard_condition")
        + ("add_event", "wait", "get_ready_entities", "is_ready", "destroy_when_not_in_use"),
    ),
    "_rclpy.Subscription": (_rclpy.Subscription, ("take_message", "pointer")),
    "_rclpy.Timer": (_rclpy.Timer, ("is_timer_ready", "call_timer", "pointer")),
    "_rclpy.Service": (_rclpy.Service, ("service_take_request", "pointer")),
    "rclpy.executors.Executor": (
        Executor,
        ("_make_handler", "_take_waitable", "_take_client", "_take_guard_condition", "_take_timer")
        + ("_take_subscription", "_take_service"),
    ),
    "rclpy.subscription.Subscription": (Subscription, ("CallbackType",)),
}
#: Attributes rclpy's Executor sets on each instance.
EXECUTOR_STATE = ("_context", "_guard", "_sigint_gc", "_is_shutdown", "_tasks", "_tasks_lock")


def missing_api(executor: Executor) -> list[str]:
    """The private rclpy names this module needs that this rclpy (or ``executor``) lacks; empty when all are there."""
    missing = [
        f"{owner}.{name}" for owner, (obj, names) in PRIVATE_API.items() for name in names if not hasattr(obj, name)
    ]
    return missing + [f"Executor().{name}" for name in EXECUTOR_STATE if not hasattr(executor, name)]


def node_executor(node: Node) -> Executor:
    """An executor for ``node``'s context: a :class:`KeptWaitSetExecutor`, or rclpy's SingleThreadedExecutor (and a
    warning in ``node``'s log) on an rclpy it does not fit."""
    executor = KeptWaitSetExecutor(context=node.context)
    missing = missing_api(executor)
    if not missing:
        return executor
    executor.shutdown()
    node.get_logger().warning(
        f"this rclpy lacks {', '.join(missing)}: spinning on rclpy's SingleThreadedExecutor, "
        "which rebuilds its wait set on every wake (more CPU a frame; mapval_ros/node/executor.py)"
    )
    return SingleThreadedExecutor(context=node.context)


@dataclass
class _Prepared:
    """The entities of the executor's nodes, prepared for one wait set: what a wake adds and looks up."""

    wait_set: Any
    guard: int  # the pointer of the executor's guard condition: rclpy's "something changed"
    adds: list[tuple[Callable[[Any], int], Any]] = field(default_factory=list)
    waitables: list[tuple[Any, Any]] = field(default_factory=list)  # (waitable, its node): added by their own code
    events: list[tuple[Any, Any, int]] = field(default_factory=list)  # (EventHandler, its node, its event's index)
    by_pointer: dict[str, dict[int, tuple[Any, Any]]] = field(default_factory=dict)  # kind → pointer → (entity, node)


#: The kinds of entity a wake serves, in the order rclpy's executor serves them (waitables come first).
KINDS = ("timer", "subscription", "guard_condition", "client", "service")


class KeptWaitSetExecutor(SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor whose :meth:`spin` rebuilds its wait set only when its entities change."""

    def spin(self) -> None:
        """Run callbacks until :meth:`shutdown` (returns), the context's shutdown or Ctrl-C (raise, as rclpy's)."""
        while self._context.ok() and not self._is_shutdown:
            with ExitStack() as held:
                prepared = self._prepare(held)
                while self._wake(prepared):
                    pass

    def _prepare(self, held: ExitStack) -> _Prepared:
        """One wait set for every live entity of every node, their handles entered into ``held``."""
        entities: dict[str, list[tuple[Any, Any]]] = {kind: [] for kind in KINDS}
        waitables: list[tuple[Any, Any]] = []
        for node in self.get_nodes():
            for kind, items in _node_entities(node).items():
                entities[kind] += [(item, node) for item in items if _entered(held, item.handle)]
            waitables += [(waitable, node) for waitable in node.waitables if _entered(held, waitable)]
        own_guards = [self._guard.handle, self._sigint_gc.handle]
        for handle in own_guards:
            held.enter_context(handle)
        count = NumberOfEntities(*(len(entities[kind]) for kind in ("subscription", "guard_condition")))
        count += NumberOfEntities(0, len(own_guards), *(len(entities[kind]) for kind in ("timer", "client", "service")))
        for waitable, _ in waitables:
            count += waitable.get_num_entities()
        context: Any = self._context.handle
        held.enter_context(context)
        wait_set = _rclpy.WaitSet(
            count.num_subscriptions,
            count.num_guard_conditions,
            count.num_timers,
            count.num_clients,
            count.num_services,
            count.num_events,
            context,
        )
        held.callback(wait_set.destroy_when_not_in_use)
        prepared = _Prepared(wait_set, self._guard.handle.pointer)
        prepared.adds += [(wait_set.add_guard_condition, handle) for handle in own_guards]
        wait_set.clear_entities()
        for waitable, node in waitables:  # a QoS event handler's event goes in directly, at the index rcl gives it
            event = _event_of(waitable)
            if event is None:
                prepared.waitables.append((waitable, node))
            else:
                waitable._event_index = wait_set.add_event(event)  # the same after each clear, in the same order
                prepared.events.append((waitable, node, waitable._event_index))
                prepared.adds.append((wait_set.add_event, event))
        for kind, items in entities.items():
            add = getattr(wait_set, f"add_{kind}")
            prepared.adds += [(add, entity.handle) for entity, _ in items]
            prepared.by_pointer[kind] = {entity.handle.pointer: (entity, node) for entity, node in items}
        return prepared

    def _wake(self, prepared: _Prepared) -> bool:
        """Wait once and run what is ready; False when the entities must be prepared again (or spin must end)."""
        if self._tasks:
            self._run_tasks()
        wait_set = prepared.wait_set
        wait_set.clear_entities()
        for add, handle in prepared.adds:
            add(handle)
        for waitable, _ in prepared.waitables:
            waitable.add_to_wait_set(wait_set)
        wait_set.wait(-1)
        if self._is_shutdown:
            return False
        if not self._context.ok():
            raise ExternalShutdownException()
        is_ready = wait_set.is_ready
        ready = [
            (waitable, node, "waitable")
            for waitable, node, index in prepared.events
            if is_ready("event", index) and waitable.is_ready(wait_set)  # the second marks it for its take_data
        ]
        ready += [(waitable, node, "waitable") for waitable, node in prepared.waitables if waitable.is_ready(wait_set)]
        changed = False
        for kind in KINDS:
            by_pointer = prepared.by_pointer[kind]
            for pointer in wait_set.get_ready_entities(kind):
                if pointer in by_pointer:
                    entity, node = by_pointer[pointer]
                    ready.append((entity, node, kind))
                elif pointer == prepared.guard:  # rclpy's "something changed"
                    changed = True
                # the signal guard, neither, only wakes the wait: Python's handler raises once it returns
        for entity, node, kind in ready:
            if self._is_shutdown or not self._context.ok():
                return False
            self._run(entity, node, kind)
        return not changed

    def _run(self, entity: Any, node: Any, kind: str) -> None:
        """Run one ready entity's callback: directly when it is a plain function, else through rclpy's handler."""
        direct = _DIRECT.get(kind)
        if direct is not None and not inspect.iscoroutinefunction(entity.callback):
            direct(entity)
            return
        if kind == "guard_condition":
            entity._executor_triggered = True  # what rclpy's executor marks before its handler takes it
        self._finish(self._make_handler(entity, node, getattr(self, f"_take_{kind}")))

    def _run_tasks(self) -> None:
        """Run (or resume) the tasks that wait, newest first as rclpy's executor does, and forget the finished."""
        with self._tasks_lock:
            tasks = list(self._tasks)
        for task, _, _ in reversed(tasks):
            if not task.executing() and not task.done():
                self._finish(task)
        with self._tasks_lock:
            self._tasks = [t for t in self._tasks if not t[0].done() and not t[0].cancelled()]

    @staticmethod
    def _finish(task: Any) -> None:
        task()
        if task.exception() is not None:
            raise task.exception()


def _node_entities(node: Any) -> dict[str, Any]:
    return {
        "timer": node.timers,
        "subscription": node.subscriptions,
        "guard_condition": node.guards,
        "client": node.clients,
        "service": node.services,
    }


def _event_of(waitable: Any) -> Any:
    """The rcl event of one of rclpy's own QoS event handlers, to add without its Python; None for other waitables."""
    kind = type(waitable)
    if kind.add_to_wait_set is not EventHandler.add_to_wait_set or kind.is_ready is not EventHandler.is_ready:
        return None
    return getattr(waitable, "_EventHandler__event", None)


def _entered(held: ExitStack, handle: Any) -> bool:
    """Hold ``handle`` in use while waited on; False for one already destroyed (skipped, as rclpy's executor does)."""
    try:
        held.enter_context(handle)
    except InvalidHandle:
        return False
    return True


def _call_timer(timer: Any) -> None:
    try:
        with timer.handle:
            if not timer.handle.is_timer_ready():  # rclpy's check: rcl reports a cancelled timer as ready
                return
            timer.handle.call_timer()
    except InvalidHandle:  # destroyed since the wait: skipped, as rclpy's executor does
        return
    timer.callback()


def _take_message(sub: Any) -> None:
    try:
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
    except InvalidHandle:
        return
    if taken is None:
        return
    if sub._callback_type is Subscription.CallbackType.MessageOnly:
        sub.callback(taken[0])
    else:
        sub.callback(*taken)


def _serve_request(srv: Any) -> None:
    try:
        with srv.handle:
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
    except InvalidHandle:
        return
    if header is not None:
        srv.send_response(srv.callback(request, srv.srv_type.Response()), header)


#: The kinds whose plain-function callbacks a wake calls itself (the others go through rclpy's handler).
_DIRECT: dict[str, Callable[[Any], None]] = {
    "timer": _call_timer,
    "subscription": _take_message,
    "service": _serve_request,
}
