"""Parameters declared once: a ``ParamSpec`` holds a parameter's name, default (which fixes its
type), meaning, unit and limits. The algorithms' parameter dataclasses declare their fields with
``param`` (the spec rides in the field's metadata), and everything else is read from there: the
nodes' ROS parameters, the default params files and JSON schemas, the README's tables, the offline
runs' configs, the commands' checks."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]
T = TypeVar("T")
SPEC = "param_spec"  # the field metadata key of a spec
NESTED = "param_nested"  # the field metadata key of a nested parameter dataclass: its renames and selection
_SCALARS = {bool: "bool", int: "integer", float: "double", str: "string"}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (which fixes the type), meaning, unit and limits."""

    name: str
    default: ParamValue
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    unit: str = ""
    read_only: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.default, tuple):
            object.__setattr__(self, "default", list(self.default))
        if isinstance(self.default, list) and not self.default:
            raise ValueError(f"{self.name}: an array parameter needs a non-empty default to fix its type")

    @property
    def scalar_type(self) -> type:
        return type(self.default[0]) if isinstance(self.default, list) else type(self.default)

    @property
    def type_name(self) -> str:
        name = _SCALARS[self.scalar_type]
        return f"{name} array" if isinstance(self.default, list) else name

    def check(self, value: Any) -> str | None:
        """Why ``value`` is not allowed (type, range, choices), or None."""
        values = value if isinstance(value, list) else [value]
        if isinstance(value, list) != isinstance(self.default, list):
            return f"expected {self.type_name}, got {value!r}"
        for v in values:
            if not _of_type(v, self.scalar_type):
                return f"expected {self.type_name}, got {value!r}"
            if self.scalar_type in (int, float) and not math.isfinite(v):
                return f"must be finite, got {v}"
            if self.min is not None and self.scalar_type in (int, float) and v < self.min:
                return f"must be >= {self.min:g}, got {v}"
            if self.max is not None and self.scalar_type in (int, float) and v > self.max:
                return f"must be <= {self.max:g}, got {v}"
        return self.check_choice(value)

    def check_choice(self, value: ParamValue) -> str | None:
        """A reason the value is not allowed by ``choices``, else None."""
        if self.choices is None:
            return None
        values = value if isinstance(value, list) else [value]
        bad = [v for v in values if v not in self.choices]
        return f"{bad[0]!r} is not one of {', '.join(self.choices)}" if bad else None

    def limits_text(self) -> str:
        limits = []
        if self.min is not None:
            limits.append(f">= {self.min}")
        if self.max is not None:
            limits.append(f"<= {self.max}")
        if self.choices:
            limits.append("one of " + ", ".join(self.choices))
        return ", ".join(limits) or "-"

    def default_text(self) -> str:
        return ", ".join(map(str, self.default)) if isinstance(self.default, list) else str(self.default)

    def doc_row(self) -> str:
        """A markdown table row (name | type | default | unit | limits | meaning) for README."""
        return (f"| `{self.name}` | {self.type_name} | `{self.default_text()}` | {self.unit or '-'} | "
                f"{self.limits_text()} | {self.description} |")


def _of_type(value: Any, kind: type) -> bool:
    if kind is bool:
        return isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, kind) and not isinstance(value, bool)


def param(default: Any, description: str, *, unit: str = "", min: float | None = None,
          max: float | None = None, choices: Sequence[str] | None = None) -> Any:
    """A dataclass field that is a parameter: its default and its spec (named after the field)."""
    spec = {"description": description, "unit": unit, "min": min, "max": max,
            "choices": tuple(choices) if choices is not None else None}
    return dataclasses.field(default=default, metadata={SPEC: spec})


def nested(factory: type, rename: Mapping[str, str] | None = None, only: Sequence[str] | None = None) -> Any:
    """A dataclass field holding another parameter dataclass, whose parameters are this one's
    (``rename``: field -> parameter name where they differ; ``only``: the fields that are parameters)."""
    return dataclasses.field(default_factory=factory,
                             metadata={NESTED: {"rename": dict(rename or {}), "only": tuple(only) if only else None}})


def specs_of(cls: type) -> tuple[ParamSpec, ...]:
    """The parameters a parameter dataclass declares, nested ones in their place."""
    out: list[ParamSpec] = []
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if SPEC in f.metadata:
            out.append(ParamSpec(f.name, f.default, **f.metadata[SPEC]))  # type: ignore[arg-type]
        elif NESTED in f.metadata:
            how = f.metadata[NESTED]
            inner = specs_of(f.default_factory)  # type: ignore[misc]
            out += [dataclasses.replace(s, name=how["rename"].get(s.name, s.name)) for s in inner
                    if how["only"] is None or s.name in how["only"]]
    return tuple(out)


def from_values(cls: type[T], values: Mapping[str, Any], where: str = "") -> T:
    """``cls`` with each parameter that ``values`` names taken from it (checked against its spec:
    a ValueError names the parameter), the others at their defaults; nested dataclasses alike."""
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if SPEC in f.metadata and f.name in values:
            kwargs[f.name] = _checked(ParamSpec(f.name, f.default, **f.metadata[SPEC]), values[f.name], where)
        elif NESTED in f.metadata:
            how = f.metadata[NESTED]
            named = {field: how["rename"].get(field, field) for field in _spec_fields(f.default_factory)
                     if how["only"] is None or field in how["only"]}
            kwargs[f.name] = from_values(f.default_factory, {k: values[v] for k, v in named.items() if v in values},
                                         where)
    return cls(**kwargs)


def _spec_fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if SPEC in f.metadata]  # type: ignore[arg-type]


def _checked(spec: ParamSpec, value: Any, where: str) -> Any:
    if isinstance(value, tuple):
        value = list(value)
    if spec.scalar_type is float and not isinstance(value, (bool, list)) and isinstance(value, int):
        value = float(value)
    reason = spec.check(value)
    if reason:
        raise ValueError(f"{where}parameter '{spec.name}': {reason}")
    return tuple(value) if isinstance(spec.default, list) and isinstance(value, list) else value


class ParameterSet:
    """A parameter dataclass's two readers as class methods: its parameters (``specs_of``) and an
    instance from parameter values (``from_values``)."""

    @classmethod
    def parameters(cls) -> tuple[ParamSpec, ...]:
        return specs_of(cls)

    @classmethod
    def from_values(cls: type[T], values: Mapping[str, Any], where: str = "") -> T:
        return from_values(cls, values, where)
