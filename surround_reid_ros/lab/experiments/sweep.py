"""Parameter sweeps from the command line: ``NAME=V1,V2`` settings over parameter dataclasses.

`tune-fusion` (FusionParams, and SpatialParams under ``spatial.``) and `tune-tracker`
(CameraTrackerParams) read their ``--set`` / ``--base`` options with this one parser, so a
setting is typed and checked the same way in both: each value has its field's type (bool, int,
float, or one of a ``Literal``'s choices), and a wrong name or value is a one-line
``UserError`` naming what would do.

A *schema* maps a prefix to the dataclass whose fields it names: ``{"": FusionParams,
"spatial.": SpatialParams}`` reads ``threshold=0.5`` and ``spatial.ground_sigma_m=0.4``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from typing import Any, Literal, get_args, get_origin, get_type_hints

from surround_reid_ros.core.errors import UserError

Schema = Mapping[str, type]  # prefix -> parameter dataclass
Assignment = list[tuple[str, Any]]  # (NAME, value) pairs that make one variant
_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def _split(name: str, schema: Schema) -> tuple[str, str]:
    """(prefix, field name) of NAME: the longest prefix of the schema that NAME starts with."""
    prefix = max((p for p in schema if name.startswith(p)), key=len, default=None)
    return (prefix, name[len(prefix):]) if prefix is not None else ("", name)


def _kind(cls: type, attr: str) -> type | tuple[str, ...] | None:
    """The field's value type, or its choices for a ``Literal`` field; None for no such field."""
    names = {f.name for f in fields(cls)}
    if attr not in names:
        return None
    hint = get_type_hints(cls)[attr]
    if get_origin(hint) is Literal:
        return tuple(get_args(hint))
    return type(getattr(cls(), attr))


def parse_value(name: str, kind: type | tuple[str, ...], text: str) -> Any:
    """One value of a setting, as the field's type."""
    text = text.strip()
    if isinstance(kind, tuple):
        if text in kind:
            return text
        raise UserError(f"{name} is one of {', '.join(kind)}, got {text!r}")
    if kind is bool:
        if text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise UserError(f"{name} is a bool (true/false), got {text!r}")
    try:
        return kind(text)
    except ValueError:
        raise UserError(f"{name} is {'an int' if kind is int else 'a float'}, got {text!r}") from None


def parse_setting(text: str, schema: Schema, what: str) -> tuple[str, list[Any]]:
    """``"threshold=0.5,0.6"`` -> ("threshold", [0.5, 0.6]), each value of the field's type;
    ``what`` names the parameters in errors ("fusion parameter")."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name or not values.strip():
        raise UserError(f"a setting is NAME=VALUE[,VALUE...], got {text!r}")
    prefix, attr = _split(name, schema)
    kind = _kind(schema[prefix], attr) if prefix in schema else None
    if kind is None:
        known = [p + f.name for p, cls in schema.items() for f in fields(cls)]
        raise UserError(f"unknown {what} {name!r}; one of: {', '.join(known)}")
    return name, [parse_value(name, kind, v) for v in values.split(",")]


def parse_base(texts: Sequence[str], schema: Schema, what: str, option: str = "--base") -> Assignment:
    """``--base`` settings (or one ``--variant``'s): one value each, each parameter once."""
    settings = [parse_setting(t, schema, what) for t in texts]
    if any(len(values) > 1 for _, values in settings):
        raise UserError(f"{option} takes one value per parameter (NAME=VALUE)")
    names = [name for name, _ in settings]
    if len(set(names)) < len(names):
        raise UserError(f"{option} names a parameter twice: {' '.join(texts)}")
    return [(name, values[0]) for name, values in settings]


def parse_variants(groups: Sequence[Sequence[str]], schema: Schema, what: str) -> list[Assignment]:
    """``--variant NAME=VALUE [NAME=VALUE ...]`` options: each one variant that sets several
    parameters together (``template_update=iou_t t1=0.9 t2=0.99``), which one-at-a-time
    ``--set`` values cannot express."""
    return [parse_base(group, schema, what, "--variant") for group in groups]


def apply(params: Mapping[str, Any], assignment: Assignment, schema: Schema) -> dict[str, Any]:
    """The parameter objects (prefix -> dataclass instance) with ``assignment`` set on them."""
    out = dict(params)
    for name, value in assignment:
        prefix, attr = _split(name, schema)
        out[prefix] = replace(out[prefix], **{attr: value})
    return out


def assignments(settings: Sequence[tuple[str, list]], grid: bool = False) -> list[Assignment]:
    """One assignment per value, the others left at the base (one factor at a time); with
    ``grid``, one per combination of every setting's values."""
    if grid:
        names = [n for n, _ in settings]
        return [list(zip(names, combo, strict=True)) for combo in itertools.product(*(v for _, v in settings))]
    return [[(n, v)] for n, values in settings for v in values]


def variant_name(assignment: Assignment) -> str:
    return " ".join(f"{n}={v}" for n, v in assignment)


def variants(defaults: Mapping[str, Any], settings: Sequence[tuple[str, list]], schema: Schema,
             grid: bool = False, base: Assignment = (),
             extra: Sequence[Assignment] = ()) -> list[tuple[str, dict[str, Any]]]:
    """(name, parameter objects) per variant: "defaults" (moved by ``base``) first, then one per
    assignment of the settings, then the ``extra`` assignments (``--variant``), each kept when it
    changes something and under a name not taken."""
    based = apply(defaults, list(base), schema)
    out = [("defaults", based)]
    for assignment in [*assignments(settings, grid), *extra]:
        name, moved = variant_name(assignment), apply(based, assignment, schema)
        if moved != based and all(n != name for n, _ in out):
            out.append((name, moved))
    return out
