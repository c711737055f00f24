"""Typed node parameters: one schema per node, used for declaring, documenting and checking.

A node lists its parameters as ``ParamSpec``s; the base node declares them with
ROS parameter descriptors (type, description, range, read-only), so that a
params file with a wrong type is rejected by rclpy and reported in one line.
"""

from __future__ import annotations

from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]

_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "bool",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BOOL_ARRAY: "bool array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}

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


def type_name(param_type: int) -> str:
    return _TYPE_NAMES.get(param_type, f"type {param_type}")


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: name, default (which fixes the type), meaning, limits."""

    name: str
    default: ParamValue
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.default, list) and not self.default:
            raise ValueError(f"{self.name}: an array parameter needs a non-empty default to fix its type")

    @property
    def type(self) -> int:
        if isinstance(self.default, list):
            return _ARRAY_TYPES[type(self.default[0])]
        return _SCALAR_TYPES[type(self.default)]

    @property
    def type_name(self) -> str:
        return type_name(self.type)

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        desc = ParameterDescriptor(name=self.name, type=self.type, description=text, read_only=self.read_only)
        if self.min is not None or self.max is not None:
            low = self.min if self.min is not None else -1e300
            high = self.max if self.max is not None else 1e300
            if self.type == ParameterType.PARAMETER_INTEGER:
                desc.integer_range = [IntegerRange(from_value=int(max(low, -(2**62))), to_value=int(min(high, 2**62)))]
            elif self.type == ParameterType.PARAMETER_DOUBLE:
                desc.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
        return desc

    def check_choice(self, value: ParamValue) -> str | None:
        """A reason the value is not allowed by ``choices``, else None (ranges are rclpy's)."""
        if self.choices is None:
            return None
        values = value if isinstance(value, list) else [value]
        bad = [v for v in values if v not in self.choices]
        return f"{bad[0]!r} is not one of {', '.join(self.choices)}" if bad else None

    def doc_row(self) -> str:
        """A markdown table row (name | type | default | limits | meaning) for README."""
        limits = []
        if self.min is not None:
            limits.append(f">= {self.min}")
        if self.max is not None:
            limits.append(f"<= {self.max}")
        if self.choices:
            limits.append("one of " + ", ".join(self.choices))
        default = ", ".join(map(str, self.default)) if isinstance(self.default, list) else self.default
        return f"| `{self.name}` | {self.type_name} | `{default}` | {', '.join(limits) or '-'} | {self.description} |"
