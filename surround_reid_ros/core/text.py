"""Plain-text tables for terminals: what the commands, `status` and the scorer print. A value that
is missing or NaN (an empty denominator) prints as "-"."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

Value = float | int | None


def format_value(value: Value, digits: int = 3, percent: bool = False) -> str:
    """Integers as they are, rates with ``digits`` decimals (``percent``: x100 with two decimals fewer)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, numbers.Integral):
        return str(value)
    return f"{100 * value:.{max(digits - 2, 0)}f}" if percent else f"{value:.{digits}f}"


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]], title: str | None = None,
                 rule_before: Sequence[int] = (), left: Sequence[int] = (0,)) -> str:
    """Monospaced columns: those in ``left`` (the first) left-aligned, the others right-aligned; a
    rule before rows in ``rule_before``."""
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows, strict=True)]

    def line(cells: Sequence[str]) -> str:
        parts = [c.ljust(w) if k in left else c.rjust(w) for k, (c, w) in enumerate(zip(cells, widths, strict=True))]
        return "  ".join(parts).rstrip()

    rule = "-" * len(line(header))
    out = [title] if title else []
    out += [line(header), rule]
    for index, row in enumerate(rows):
        if index in rule_before:
            out.append(rule)
        out.append(line(row))
    return "\n".join(out) + "\n"
