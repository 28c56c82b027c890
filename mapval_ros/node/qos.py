"""The subscriptions' QoS (the ``qos.*`` parameters), and what a publisher that cannot connect or lost messages say.

A publisher whose QoS does not match (best-effort against a reliable
subscription) is never connected and no message says so; the event callbacks put
the reason into the inputs status and the log, so a user sees why nothing arrives.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.event_handler import QoSMessageLostInfo, QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_policy_name_from_kind

from ..runtime.inputs import InputMonitor
from ..runtime.settings import Settings


def subscription_qos(settings: Settings) -> QoSProfile:
    """Keep-last ``qos.depth``, reliable or best-effort as ``qos.reliability`` says."""
    reliable = settings["qos.reliability"] == "reliable"
    return QoSProfile(
        depth=int(settings["qos.depth"]),
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
    )


def input_events(
    inputs: InputMonitor, key: str, reliability: str, warn: Callable[[str], None]
) -> SubscriptionEventCallbacks:
    """Say so when a publisher cannot connect (e.g. best-effort against our reliable) or messages are lost."""

    def incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
        policy = qos_policy_name_from_kind(info.last_policy_kind)
        reason = f"a publisher's QoS is incompatible ({policy}); this subscription is {reliability}" + (
            "; set qos.reliability:=best_effort to accept best-effort publishers" if policy == "RELIABILITY" else ""
        )
        inputs.reject(key, reason)
        warn(f"{inputs.inputs[key].topic}: {reason}")

    def lost(info: QoSMessageLostInfo) -> None:
        inputs.lost(key, info.total_count_change)

    return SubscriptionEventCallbacks(incompatible_qos=incompatible, message_lost=lost)
