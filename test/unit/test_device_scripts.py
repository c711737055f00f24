"""The prepared GPU check (tools/device_check.sh) still matches the CLI it calls.

The device machine is lent for 15 minutes a session, so a script that fails there on a renamed
option or a sequence that no longer exists costs the whole budget. Running it needs that machine;
what can be checked here is that both scripts are valid bash and that every command the check
runs with its defaults parses with today's `surround-reid` parser.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from surround_reid_ros.cli import build_parser
from surround_reid_ros.lab.simulation.benchmark import sequences

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "tools" / "device_check.sh"
WHEELS = ROOT / "tools" / "device_wheels.sh"


def defaults(script: Path) -> dict[str, str]:
    """``NAME=${NAME:-value}`` lines: the script's environment defaults."""
    return {m[1]: m[2] for m in re.finditer(r"^(\w+)=\$\{\1:-(.*)\}$", script.read_text(), re.M)}


@pytest.mark.parametrize("script", [CHECK, WHEELS], ids=lambda p: p.name)
def test_the_device_scripts_are_valid_bash(script: Path) -> None:
    result = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_every_command_of_the_device_check_parses_with_todays_cli() -> None:
    text = CHECK.read_text()
    env = defaults(CHECK)
    assert {"SEQ", "RATES", "TRACKER_ARGS", "GRAPH_ARGS"} <= set(env)
    # the three surround-reid calls, as the script makes them
    for call in ('-m surround_reid_ros simulate --benchmark "$WORK/bench" --only "$SEQ" --jobs 1',
                 "-m surround_reid_ros bench tracker $TRACKER_ARGS",
                 '-m surround_reid_ros bench graph --bag "$BAG" --rates $RATES $GRAPH_ARGS'):
        assert call in text, f"device_check.sh no longer runs: {call}"
    parser = build_parser()
    simulate = parser.parse_args(["simulate", "--benchmark", "/tmp/b", "--only", env["SEQ"], "--jobs", "1"])
    assert simulate.only == [env["SEQ"]]
    tracker = parser.parse_args(["bench", "tracker", *shlex.split(env["TRACKER_ARGS"])])
    assert tracker.configs == ["light", "resnet50"] and tracker.targets == [1, 4, 8, 16]
    graph = parser.parse_args(["bench", "graph", "--bag", "/tmp/bag", "--rates", *env["RATES"].split()])
    assert graph.rates == [float(r) for r in env["RATES"].split()]
    assert env["GRAPH_ARGS"] == "" and not graph.processes
    assert parser.parse_args(["bench", "graph", "--bag", "/tmp/bag", "--rates", "1.0", "--processes"]).processes
    # the sequence it simulates is one of the benchmark's, in the split the bench reads
    (spec,) = [s for s in sequences() if s.name == env["SEQ"]]
    assert spec.split == "test"


def test_the_msg_defs_build_the_check_runs_takes_its_options() -> None:
    assert "tools/build_msgs.py --src msg_defs --build" in CHECK.read_text()
    usage = subprocess.run([sys.executable, str(ROOT / "tools" / "build_msgs.py"), "--help"],
                           capture_output=True, text=True, cwd=ROOT)
    assert usage.returncode == 0, usage.stderr
    assert all(flag in usage.stdout for flag in ("--src", "--build", "--jobs"))
