"""Declaring a node parameter with its descriptor and range: one implementation for all nodes."""

from __future__ import annotations

from typing import Any, cast

from gaze_object_detector.core.detector import check_operating, schedule_problem
from gaze_object_detector.core.errors import GazeDetectorError
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter


def declare_parameter(node: Node, name: str, default: Any, description: str,
                      read_only: bool = False, low: float | None = None,
                      high: float | None = None,
                      error: type[GazeDetectorError] = GazeDetectorError) -> Any:
    """Declare one parameter with its descriptor (and range, for numbers); return its value.

    Raises:
        GazeDetectorError: (or ``error``) the given value has the wrong type or lies outside
            the range; the message names the parameter, what is allowed and an example.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if isinstance(default, bool) or low is None or high is None:
        pass
    elif isinstance(default, int):
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=1)]
    else:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(high), step=0.0)]
    try:
        return node.declare_parameter(name, default, descriptor).value
    except ParameterException as err:
        kind = type(default).__name__
        article = 'an' if kind[0] in 'aeiou' else 'a'
        allowed = f' in [{low:g}, {high:g}]' if low is not None and high is not None else ''
        raise error(f'parameter {name}: {err} (expected {article} {kind}{allowed}, e.g. '
                    f'-p {name}:={default!r})') from None


def validate_changes(schedule: dict[str, Any], params: list[Parameter]) -> SetParametersResult:
    """Check a run-time change of the detector's parameters (the set-parameters callback).

    ``schedule`` holds the current schedule values (``schedule_problem``'s arguments); the
    result names the first problem, with what to use instead.
    """
    schedule = dict(schedule)
    for param in params:
        value = param.value
        if param.name in schedule:
            schedule[param.name] = value
        if param.name in ('publish_heatmap', 'enabled') and not isinstance(value, bool):
            return SetParametersResult(
                successful=False, reason=f'{param.name}={value!r}: use true or false')
        try:
            check_operating(param.name, value)
        except GazeDetectorError as err:
            return SetParametersResult(successful=False, reason=str(err))
    problem = schedule_problem(**schedule)
    if problem is not None:
        return SetParametersResult(successful=False, reason=problem)
    return SetParametersResult(successful=True)


#: The values rclpy's QoS overrides allow, per policy (rclpy.qos_overriding_options).
QOS_OVERRIDE_VALUES = {'reliability': 'reliable, best_effort or system_default',
                       'history': 'keep_last, keep_all or system_default',
                       'durability': 'volatile, transient_local or system_default',
                       'depth': 'an integer in [0, 2**31 - 1] (0 = the default)'}


def qos_override_problem(node: Node, err: BaseException | None = None, topic: str = 'gaze',
                         entity: str = 'subscription') -> str | None:
    """Name the QoS override parameters of one topic that are malformed, with what is allowed.

    ``topic`` and ``entity`` (``subscription`` or ``publisher``) say whose overrides. Before
    the entity exists (``err`` None) the overrides are read from what the node was given
    (rclpy's ``_parameter_overrides``: a bad depth would otherwise make rcl print its error
    state before failing); after rclpy rejected one (``err``), from the declared parameters.
    None when nothing is wrong (and no ``err``).
    """
    prefix = f'qos_overrides.{node.resolve_topic_name(topic)}.{entity}'
    if err is None:
        overrides = getattr(node, '_parameter_overrides', {})
        given = {name[len(prefix) + 1:]: param.value for name, param in overrides.items()
                 if name.startswith(prefix + '.')}
    else:
        # rclpy annotates the values as raw parameter values; they are Parameter objects
        # (its own ``_parameters``).
        declared = cast('dict[str, Parameter]', node.get_parameters_by_prefix(prefix))
        given = {name: param.value for name, param in declared.items()}
    bad = [f'{prefix}.{name}:={value} ({QOS_OVERRIDE_VALUES[name]})'
           for name, value in sorted(given.items()) if name in QOS_OVERRIDE_VALUES
           and not _qos_value_ok(name, value)]
    if not bad and err is None:
        return None
    reason = '; '.join(bad) or f'{type(err).__name__}: {err}'
    return f'bad QoS override of {topic}: {reason}'


def _qos_value_ok(policy: str, value: object) -> bool:
    if policy == 'depth':
        return isinstance(value, int) and 0 <= value < 2 ** 31
    allowed = QOS_OVERRIDE_VALUES[policy].replace(' or ', ', ').split(', ')
    return isinstance(value, str) and value.lower() in allowed
