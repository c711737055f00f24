"""A ``core.params.ParamSpec`` as rclpy declares it: its ROS type and a parameter descriptor (type,
description with unit and choices, range, read-only), so that a params file with a wrong type is
rejected by rclpy and reported in one line."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from surround_reid_ros.core.params import ParamSpec

_SCALAR_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}


def ros_type(spec: ParamSpec) -> int:
    """The rcl_interfaces ParameterType of the spec's default."""
    return (_ARRAY_TYPES if isinstance(spec.default, list) else _SCALAR_TYPES)[spec.scalar_type]


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = spec.description + (f" [{spec.unit}]" if spec.unit else "")
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    kind = ros_type(spec)
    desc = ParameterDescriptor(name=spec.name, type=kind, description=text, read_only=spec.read_only)
    if spec.min is not None or spec.max is not None:
        low = spec.min if spec.min is not None else -1e300
        high = spec.max if spec.max is not None else 1e300
        if kind == ParameterType.PARAMETER_INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(max(low, -(2**62))), to_value=int(min(high, 2**62)))]
        elif kind == ParameterType.PARAMETER_DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
    return desc
