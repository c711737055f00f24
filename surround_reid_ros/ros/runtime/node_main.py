"""The node executables (``ros2 run surround_reid_ros <node>``, launch_ros, ``launch --processes``):
init, construct, spin, as ``surround-reid node TYPE`` runs one; a user's mistake (a params file,
a parameter) is one line and exit status 2, not a traceback."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.ros.runtime.launcher import run_single_node


def run(node_type: str, argv: Sequence[str] | None = None) -> None:
    """Run one node of ``node_type`` until Ctrl-C or SIGTERM and exit with its status."""
    try:
        status = run_single_node(node_type, sys.argv[1:] if argv is None else list(argv))
    except UserError as exc:
        print(f"{node_type}: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        sys.exit(130)
    sys.exit(status)


def sensor_monitor() -> None:
    run("sensor_monitor")


def camera_tracker() -> None:
    run("camera_tracker")


def fusion() -> None:
    run("fusion")
