"""Argument types shared by the commands: numbers in bounds, image sizes, output files, scenarios,
each with a one-line message that names what was expected."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from surround_reid_ros.core.errors import UserError


class AddCommand(Protocol):
    """What a command group's ``register`` is handed: adds one subcommand and returns its parser."""

    def __call__(self, name: str, func: Callable[[argparse.Namespace], int], help_text: str
                 ) -> argparse.ArgumentParser: ...



def image_size_arg(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise argparse.ArgumentTypeError(f"each side must be 1 to {MAX_SIDE} px, got {text!r}")
    return w, h


MAX_SIDE = 8192  # px: an image side past any camera's (and the memory of a frame of three)


def output_file(text: str) -> Path:
    """An argparse type for a file a command writes when it is done (a JSON, a plot): its folder
    is made now, so that a long run does not end on a missing or unwritable folder."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise argparse.ArgumentTypeError(f"cannot make the folder of {text}: {e.strerror or e}") from None
    if not os.access(path.parent, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write into {path.parent}")
    return path


def number(kind: type, *, above: float | None = None, least: float | None = None,
            most: float | None = None) -> Callable[[str], Any]:
    """An argparse type: a finite number of ``kind`` in the given bounds, with a message that
    names what was expected (argparse's own would name this function)."""
    what = "an integer" if kind is int else "a number"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        for ok, relation in ((above is None or value > above, f"> {above}"),
                             (least is None or value >= least, f">= {least}"),
                             (most is None or value <= most, f"<= {most}")):
            if not ok:
                raise argparse.ArgumentTypeError(f"must be {relation}, got {text}")
        return value

    return parse


positive = number(float, above=0)


non_negative = number(float, least=0)


positive_int = number(int, least=1)


non_negative_int = number(int, least=0)


fraction = number(float, least=0, most=1)


seconds_of_scene = number(float, above=0, most=3600)  # what a simulated or pattern bag may last


frame_rate = number(float, above=0, most=1000)


def known_scenario(name: str) -> str:
    """A scenario of the simulator, or a one-line error that lists them (before any work starts)."""
    from surround_reid_ros.lab.simulation.world import SCENARIOS

    if name not in SCENARIOS:
        raise UserError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    return name


# -- subcommands ---------------------------------------------------------------
