"""The node's ROS parameters: declared from :data:`~mapval_ros.runtime.settings.SPECS` with ranges, checked as a whole.

Values and their checks are ROS-free (:mod:`mapval_ros.runtime.settings`); here
they become ``ParameterDescriptor`` ranges and ``SetParametersResult`` reasons.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..errors import ConfigError, MapvalError
from ..runtime.settings import SPEC_BY_NAME, SPECS, Settings, check_value, defaults, unknown_parameter


def descriptor(name: str) -> ParameterDescriptor:
    """The parameter's description, choices, read-only flag and range, as ``ros2 param describe`` shows them."""
    spec = SPEC_BY_NAME[name]
    extra = f" (one of: {', '.join(spec.choices)})" if spec.choices else ""
    desc = ParameterDescriptor(description=spec.description + extra, read_only=not spec.runtime)
    if spec.low is not None and spec.high is not None:  # a numeric parameter has both bounds
        if isinstance(spec.low, int) and isinstance(spec.high, int):
            desc.integer_range = [IntegerRange(from_value=spec.low, to_value=spec.high, step=1)]
        else:
            desc.floating_point_range = [
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
            ]
    return desc


def declare_settings(node: Node) -> Settings:
    """Declare every parameter on ``node`` and return the settings they give; ConfigError for an unknown one."""
    for name, value in defaults().items():
        node.declare_parameter(name, value, descriptor(name))
    # rclpy keeps the parameters of --params-file and -p in _parameter_overrides (there is no public getter);
    # one the node never declared would otherwise be dropped without a word.
    for name in node._parameter_overrides:
        if not node.has_parameter(name):
            raise ConfigError(unknown_parameter(name, node.list_parameters([], 0).names))
    return Settings.from_values({p.name: p.value for p in node.get_parameters([s.name for s in SPECS])})


def changed_settings(current: Settings, params: list[Parameter]) -> tuple[SetParametersResult, Settings | None]:
    """The settings after a parameter change, or the refusal with its reason (and None)."""
    values = dict(current.values)
    for p in params:
        reason = check_value(p.name, p.value)
        if reason:
            return SetParametersResult(successful=False, reason=reason), None
        values[p.name] = p.value
    try:
        settings = Settings.from_values(values)
    except MapvalError as exc:
        return SetParametersResult(successful=False, reason=str(exc)), None
    return SetParametersResult(successful=True), settings
