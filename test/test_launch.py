"""surround-reid launch: both modes start the graph, stop on Ctrl-C, and report a node that dies."""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import pytest

from conftest import run_cli

FAILING_GRAPH = """
surround_reid_launch:
  ros__parameters:
    namespace: /test
    nodes: [monitor, failing]
    monitor:
      type: sensor_monitor
    failing:
      type: nodes_for_tests:FailingNode
/test/failing:
  ros__parameters:
    fail_after: 0.5
"""


@pytest.mark.parametrize("mode", [[], ["--processes"]], ids=["one-process", "processes"])
def test_ctrl_c_stops_the_graph_cleanly(background, mode: list[str]) -> None:
    launch = background("launch", "launch", *mode)
    launch.wait_for("graph up")
    time.sleep(1.0)
    assert launch.stop(signal.SIGINT) == 0, launch.output()
    assert "launch: stopped" in launch.output()
    assert "Traceback" not in launch.output()


@pytest.mark.parametrize("mode", [[], ["--processes"]], ids=["one-process", "processes"])
def test_a_failing_node_ends_the_launch_with_an_error(tmp_path: Path, mode: list[str]) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text(FAILING_GRAPH)
    result = run_cli("launch", "--params", params, *mode, timeout=60)
    assert result.returncode == 1, result.stderr
    assert "/test/failing" in result.stderr
    if not mode:
        assert "deliberate failure" in result.stderr


def test_a_killed_node_process_is_reported(background) -> None:
    launch = background("launch", "launch", "--processes")
    launch.wait_for("graph up")
    pid = int(re.search(r"sensor_monitor \(pid (\d+)\)", launch.output()).group(1))
    time.sleep(1.0)
    os.kill(pid, signal.SIGKILL)
    code = launch.popen.wait(timeout=30)
    assert code == 1
    assert "was killed by SIGKILL; stopping the graph" in launch.output()


def test_ros_launch_file_matches_the_launcher(tmp_path: Path) -> None:
    """launch/surround_reid.launch.py cannot run without launch_ros; check it compiles and
    that the processes it would start are the ones `launch --processes` starts."""
    import py_compile

    from surround_reid_ros.paths import default_params_file, share_dir
    from surround_reid_ros.runtime.graph import executables, load_graph

    py_compile.compile(str(share_dir() / "launch" / "surround_reid.launch.py"), doraise=True,
                       cfile=str(tmp_path / "launch.pyc"))
    graph = load_graph(default_params_file())
    specs = executables(graph)
    assert [(s.executable, s.name, s.namespace) for s in specs] == [
        (n.type, n.name, n.namespace) for n in graph.nodes
    ]
    params = tmp_path / "graph.yaml"
    params.write_text(FAILING_GRAPH)
    custom = executables(load_graph(params))[1]
    assert (custom.executable, custom.arguments) == ("surround-reid", ("node", "nodes_for_tests:FailingNode"))
