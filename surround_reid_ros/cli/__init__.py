"""The ``surround-reid`` command: one entry point, one subcommand per job, ``--help`` on each.

Each command group is a module here whose ``register`` adds its subcommands; a subcommand's
``run_*`` reads its arguments, calls into the library and prints what it returns. Errors the
user can fix (a missing bag, a wrong parameter type) print one line
``surround-reid <cmd>: error: ...`` and exit 2; a node that dies ends ``launch`` with status 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from surround_reid_ros import __version__
from surround_reid_ros.cli import ablate, bags, bench, demo, evaluate, graph, simulate, train
from surround_reid_ros.core.errors import UserError

GROUPS = (bags, graph, simulate, evaluate, train, ablate, bench, demo)  # in the order --help lists them


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="surround-reid",
        description="Vehicle re-ID across the fisheye cameras of a surround-view system (ROS 2 Jazzy).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(func=func)
        return p

    for group in GROUPS:
        group.register(add)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
        sys.stdout.flush()
    except UserError as exc:
        print(f"surround-reid {args.command}: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        sys.exit(130)
    except BrokenPipeError:  # the output went to a reader that left (`surround-reid info BAG | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error as Python exits
        sys.exit(141)
    except OSError as exc:  # the file system's answer (a folder that is not there, no space, no permission)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"surround-reid {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        sys.exit(1)
    sys.exit(status)
