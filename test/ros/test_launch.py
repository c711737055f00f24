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


def test_a_respawned_node_process_comes_back_and_a_crash_loop_ends_the_launch(tmp_path: Path, background) -> None:
    launch = background("launch", "launch", "--processes", "--respawn", "2")
    launch.wait_for("graph up")
    pid = int(re.search(r"sensor_monitor \(pid (\d+)\)", launch.output()).group(1))
    time.sleep(1.0)
    os.kill(pid, signal.SIGKILL)
    launch.wait_for("node /surround_reid/sensor_monitor respawned (pid", timeout=30)
    assert "was killed by SIGKILL; respawning it in 1 s (1 of 2 within 60 s)" in launch.output()
    new_pid = int(re.search(r"sensor_monitor respawned \(pid (\d+)\)", launch.output()).group(1))
    assert new_pid != pid and launch.popen.poll() is None  # the graph goes on
    assert launch.stop(signal.SIGINT) == 0, launch.output()
    assert "launch: stopped" in launch.output()
    # a node that fails each time it starts: respawned twice, then the launch ends, no crash loop
    params = tmp_path / "graph.yaml"
    params.write_text(FAILING_GRAPH)
    result = run_cli("launch", "--params", params, "--processes", "--respawn", "2", timeout=90)
    assert result.returncode == 1, result.stderr
    assert result.stderr.count("node /test/failing respawned") == 2
    assert "dead 3 times within 60 s (a crash loop); stopping the graph" in result.stderr
    # respawning is for processes: in one process a failure ends the process
    result = run_cli("launch", "--respawn", "1")
    assert result.returncode == 2 and "--respawn needs --processes" in result.stderr


def test_ros_launch_file_matches_the_launcher(tmp_path: Path) -> None:
    """launch/surround_reid.launch.py cannot run without launch_ros; check it compiles and
    that the processes it would start are the ones `launch --processes` starts."""
    import py_compile

    from surround_reid_ros.core.paths import default_params_file, share_dir
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.ros.runtime.graph import executables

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


def test_one_process_per_node_shares_the_cpus_among_the_network_nodes(tmp_path: Path) -> None:
    """Every network node's default of 2 torch threads, each in its own process, oversubscribes
    a small machine; `launch --processes` and the ROS launch file give them a share instead,
    unless the params file sets their threads."""
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.ros.runtime.graph import network_threads

    graph = load_graph(default_params_file())
    networks = ["/surround_reid/tracker_front", "/surround_reid/tracker_left", "/surround_reid/tracker_right",
                "/surround_reid/fusion"]
    assert network_threads(graph, cpus=2) == dict.fromkeys(networks, 1)  # no sensor monitor: it runs none
    assert network_threads(graph, cpus=16) == dict.fromkeys(networks, 4)
    assert network_threads(graph, cpus=6) == dict.fromkeys(networks, 1)
    text = default_params_file().read_text().replace("    camera: left\n", "    camera: left\n    threads: 3\n")
    params = tmp_path / "graph.yaml"
    params.write_text(text)
    assert network_threads(load_graph(params), cpus=16) == {n: 4 for n in networks if not n.endswith("left")}
    params.write_text(text + "/**:\n  ros__parameters:\n    threads: 2\n")
    assert network_threads(load_graph(params), cpus=16) == {}
    params.write_text(FAILING_GRAPH)
    assert network_threads(load_graph(params), cpus=2) == {}


def test_the_registry_knows_which_nodes_run_a_network_without_loading_them() -> None:
    """`launch --processes` only starts and watches the node processes: sharing out the threads
    must not import the nodes (OpenCV, numpy: some 60 MiB in a process that needs none)."""
    import subprocess
    import sys

    from surround_reid_ros.ros.nodes.registry import NETWORK_NODE_TYPES, NODE_TYPES, RIG_NODE_TYPES, resolve

    for name in NODE_TYPES:
        has_threads = any(spec.name == "threads" for spec in resolve(name).PARAMETERS)
        assert (name in NETWORK_NODE_TYPES) == has_threads, name
        rig = [spec for spec in resolve(name).PARAMETERS if spec.name == "rig_file"]
        assert (name in RIG_NODE_TYPES) == bool(rig) and all(spec.default == "" for spec in rig), name
    script = ("import sys\n"
              "from surround_reid_ros.core.paths import default_params_file\n"
              "from surround_reid_ros.pipeline.graph_file import load_graph\n"
              "from surround_reid_ros.ros.runtime.graph import (executables, network_threads,\n"
              "    shared_parameter_conflicts)\n"
              "import surround_reid_ros.ros.runtime.launcher\n"
              "graph = load_graph(default_params_file())\n"
              "executables(graph)\n"
              "assert shared_parameter_conflicts(graph) == []\n"
              "assert len(network_threads(graph, cpus=8)) == 4\n"
              "print(sorted(m for m in ('cv2', 'torch', 'scipy') if m in sys.modules))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_a_node_process_takes_its_share_over_the_params_files_default(background) -> None:
    from surround_reid_ros.ros.runtime.graph import usable_cpus

    launch = background("launch", "launch", "--processes")
    launch.wait_for("graph up")
    share = max(1, usable_cpus() // 4)
    assert f"torch threads /surround_reid/tracker_front: {share}" in launch.output()
    launch.wait_for(f"camera_tracker front: cpu, torch threads {share}", timeout=90)  # the node's own word
    assert launch.stop(signal.SIGINT) == 0, launch.output()


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie has ended; only its exit status is left


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_no_node_process_outlives_a_killed_launcher(background) -> None:
    """A launcher killed outright (SIGKILL: no cleanup of its own) takes its node processes with it,
    or they would go on publishing into the next graph on the same DDS domain."""
    launch = background("launch", "launch", "--processes")
    launch.wait_for("graph up")
    pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", launch.output())]
    assert len(pids) == 5 and all(_alive(p) for p in pids)
    launch.kill()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)]


QUIET_MONITOR_GRAPH = """
surround_reid_launch:
  ros__parameters:
    namespace: /test
    nodes: [monitor]
    monitor:
      type: sensor_monitor
/test/monitor:
  ros__parameters:
    stall_timeout: 0.5
"""


def test_status_prints_what_the_running_graph_says_and_checks_its_worst_level(background, tmp_path: Path) -> None:
    """`status` with no graph on the domain: one line and exit 3. With a sensor monitor whose
    cameras send nothing: its node with the WARN statuses, its inputs, exit 1 under --check."""
    import json

    alone = run_cli("status", "--seconds", "1.5", timeout=60)
    assert alone.returncode == 3, alone.stdout + alone.stderr
    assert "status: no /diagnostics on ROS_DOMAIN_ID" in alone.stderr and "(none published in 5 s)" in alone.stderr
    params = tmp_path / "graph.yaml"
    params.write_text(QUIET_MONITOR_GRAPH)
    launch = background("launch", "launch", "--params", params)
    launch.wait_for("graph up")
    time.sleep(1.0)  # past the monitor's stall_timeout
    out = tmp_path / "status.json"
    result = run_cli("status", "--seconds", "2.5", "--check", "--json", out, timeout=60)
    assert launch.stop(signal.SIGINT) == 0, launch.output()
    assert result.returncode == 1, result.stdout + result.stderr  # WARN
    text = result.stdout
    assert "1 node(s) reporting, worst level WARN" in text, text
    assert re.search(r"/test/monitor\s+WARN\s+\d+\s+\d+\s+WARN 9 inputs: no message received yet\n", text), text
    assert re.search(r"monitor\s+/cameras/left/detections\s.*no message received yet", text), text
    data = json.loads(out.read_text())
    assert data["nodes"] == ["/test/monitor"] and data["worst_level"] == "WARN"
    process = next(s for s in data["statuses"] if s["name"] == "/test/monitor: process")
    assert process["level"] == "OK" and int(process["values"]["pid"]) > 0


def test_nodes_that_must_share_the_rig_are_warned_of_when_they_do_not(tmp_path: Path) -> None:
    """The fusion projects with its rig_file, the sensor monitor checks camera_info against its
    own: given two different rigs, launch says so before it starts (one line naming both); a
    wildcard section gives every node that does not set its own."""
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.ros.runtime.graph import shared_parameter_conflicts

    shipped = default_params_file().read_text()
    assert shared_parameter_conflicts(load_graph(default_params_file())) == []
    other = str((Path.cwd() / "other_car.yaml").resolve())
    params = tmp_path / "graph.yaml"
    params.write_text(shipped.replace("/surround_reid/fusion:\n  ros__parameters:\n",
                                      "/surround_reid/fusion:\n  ros__parameters:\n    rig_file: other_car.yaml\n"))
    (line,) = shared_parameter_conflicts(load_graph(params))
    assert line == (f"params file {params.resolve()}: the nodes do not agree on rig_file: "
                    f"/surround_reid/sensor_monitor '' (the shipped default), /surround_reid/fusion '{other}'"), line
    params.write_text(shipped.replace('    rig_file: ""  ', "    rig_file: other_car.yaml  ")
                      + "/**:\n  ros__parameters:\n    rig_file: other_car.yaml\n")
    assert shared_parameter_conflicts(load_graph(params)) == []  # the monitor's own and the wildcard agree
    # as rcl reads a params file: wildcard keys apply, a later section overrides, a bare name is /name
    for extra, conflict in (("/**/fusion", True), ("/surround_reid/f*", True), ("fusion", False), ("/*", False)):
        params.write_text(shipped + f"{extra}:\n  ros__parameters:\n    rig_file: other_car.yaml\n")
        assert bool(shared_parameter_conflicts(load_graph(params))) == conflict, extra
    params.write_text(shipped.replace("    nodes: [", "    nodes: [odd, ").replace(
        "    fusion:\n      type: fusion\n", "    fusion:\n      type: fusion\n    odd:\n      type: ':Foo'\n"))
    assert shared_parameter_conflicts(load_graph(params)) == []  # a node type that does not load: the launch says so


def test_params_files_of_the_wrong_shape_are_one_error(tmp_path: Path) -> None:
    """A list where a mapping of parameters belongs, a namespace that is a number: before, a
    traceback out of the launcher."""
    from surround_reid_ros.core.errors import ParameterError
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph

    shipped = default_params_file().read_text()
    cases = ((shipped + "/**:\n  ros__parameters: [a, b]\n", "section '/**': 'ros__parameters' must be a mapping"),
             ("surround_reid_launch:\n  ros__parameters: [a, b]\n", "must be a mapping"),
             (shipped.replace("    sensor_monitor:\n      type: sensor_monitor\n",
                              "    sensor_monitor:\n      type: sensor_monitor\n      namespace: 5\n"),
              "surround_reid_launch.sensor_monitor.namespace must be an absolute namespace string"))
    for k, (text, said) in enumerate(cases):
        path = tmp_path / f"p{k}.yaml"
        path.write_text(text)
        with pytest.raises(ParameterError, match=re.escape(said)):
            load_graph(path)


def test_params_files_are_read_as_rcl_reads_them(tmp_path: Path) -> None:
    """The launcher reads a params file for the nodes to start, their threads and the rig they must
    share; rcl reads it again for each node. Both must read the same: a node name given two sections
    (PyYAML kept the last; rcl applies both), nested namespaces (the launcher refused them), nested
    parameter mappings (dotted names), wildcards inside a namespace. Checked against rclpy's own
    parameter overrides for every node the files name."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from surround_reid_ros.pipeline.graph_file import load_params_yaml

    files = {
        "dup.yaml": "/ns/a:\n  ros__parameters:\n    x: 1\n    deep: {p: 5}\n"
                    "/ns/a:\n  ros__parameters:\n    y: 2\n    deep: {q: 6}\n    x: 3\n",
        "nested.yaml": "ns:\n  a:\n    ros__parameters:\n      x: 1\n  '*':\n    ros__parameters:\n      z: [1, 2]\n"
                       "  deeper:\n    b:\n      ros__parameters: {w: hello}\n/**:\n  ros__parameters: {all: true}\n",
        # a name again is merged into its first place: the node's own value wins over the later '/**'
        "order.yaml": "/**:\n  ros__parameters: {p: 1, q: 1}\n/ns/a:\n  ros__parameters: {p: 2}\n"
                      "/**:\n  ros__parameters: {p: 3, r: 3}\n",
        # numbers as rcl types them (strtol, strtod), not as YAML 1.1 does
        "types.yaml": "/ns/a:\n  ros__parameters: {e: 1e3, u: 1_000, h: 0x10, o: 010, f: .5, i: .inf, b: yes}\n",
    }
    nodes = (("a", "/ns"), ("b", "/ns/deeper"), ("c", "/ns"), ("d", "/"))
    compared = 0
    for name, text in files.items():
        path = tmp_path / name
        path.write_text(text)
        ours = load_params_yaml(path)
        context = Context()
        rclpy.init(args=["--ros-args", "--params-file", str(path)], context=context)
        try:
            for node_name, namespace in nodes:
                node = Node(node_name, namespace=namespace, context=context)
                try:
                    theirs = {k: p.value for k, p in node._parameter_overrides.items()}
                    fqn = f"{namespace.rstrip('/')}/{node_name}"
                    got = {k: list(v) if isinstance(v, tuple | list) else v
                           for k, v in ours.node_parameters(fqn).items()}
                    want = {k: list(v) if not isinstance(v, str | bool | int | float) else v
                            for k, v in theirs.items()}
                    assert got == want, (name, fqn, got, want)
                    compared += len(want)
                finally:
                    node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
    assert compared == 4 + 3 + 2 + 2 + 1 + 3 * 4 + 7, compared  # dup 4; nested 3, 2, 2, 1; order 3 a node; types 7
    assert load_params_yaml(tmp_path / "dup.yaml").node_parameters("/ns/a") == {"x": 3, "deep.p": 5, "deep.q": 6,
                                                                                  "y": 2}


def test_the_launch_section_may_come_in_parts(tmp_path: Path) -> None:
    """The launcher's own section, split in two (rcl applies both): the second adds a node."""
    from surround_reid_ros.pipeline.graph_file import load_graph

    path = tmp_path / "graph.yaml"
    path.write_text("surround_reid_launch:\n  ros__parameters:\n    namespace: /t\n    nodes: [sensor_monitor]\n"
                    "    sensor_monitor: {type: sensor_monitor}\n"
                    "surround_reid_launch:\n  ros__parameters:\n    nodes: [sensor_monitor, m2]\n"
                    "    m2: {type: sensor_monitor}\n")
    graph = load_graph(path)
    assert [e.fqn for e in graph.nodes] == ["/t/sensor_monitor", "/t/m2"]


STUCK_NODE = """
import time
from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor
from surround_reid_ros.ros.runtime.session import ros_context
with ros_context():
    monitor = SensorMonitor("stuck_monitor", namespace="/test")
    print("up", flush=True)
    time.sleep(60)  # never spun: as a node whose executor is held by a callback that does not return
"""


def test_a_node_that_sends_no_diagnostics_though_it_publishes_them_is_stale(background, tmp_path: Path) -> None:
    """A node stuck in a callback (or busy past its diagnostics period): discovery shows its
    /diagnostics publisher and nothing comes. status left it out without a word, at the worst level
    of the others; it is now a STALE row, and --check exits 2. After a node that did send stops
    (killed: its last statuses are the window's oldest and nothing replaced it), it is STALE too."""
    import subprocess
    import sys

    params = tmp_path / "graph.yaml"
    params.write_text(QUIET_MONITOR_GRAPH)
    launch = background("launch", "launch", "--params", params)
    launch.wait_for("graph up")
    stuck = subprocess.Popen([sys.executable, "-c", STUCK_NODE], stdout=subprocess.PIPE, text=True)
    try:
        assert stuck.stdout.readline().strip() == "up"
        time.sleep(1.0)
        result = run_cli("status", "--seconds", "2.0", "--check", timeout=60)
        assert result.returncode == 2, result.stdout + result.stderr
        text = result.stdout
        assert "1 node(s) reporting, 1 not heard from, worst level STALE" in text, text
        assert re.search(r"/test/stuck_monitor\s+STALE\s+publishes /diagnostics but sent nothing in \d+\.\d s: stuck",
                         text), text
        assert re.search(r"/test/monitor\s+WARN", text), text
    finally:
        stuck.kill()
        stuck.wait()
    watch = background("watch", "status", "--seconds", "10", "--check")
    time.sleep(5.0)  # status started and heard the monitor; then the monitor goes
    assert launch.stop(signal.SIGKILL) != 0
    assert watch.popen.wait(timeout=60) == 2, watch.output()
    assert re.search(r"/test/monitor\s+STALE\s+\d+\s+\d+\s+\(stopped sending \d s before the end\)", watch.output()), (
        watch.output())



def test_params_files_that_rcl_refuses_are_one_error_before_any_node_starts(tmp_path: Path) -> None:
    """The audit: files rcl refuses were read by the launcher as if fine (a node name that starts
    with a digit or holds '-', a key beside ros__parameters, lists of mixed types or of lists);
    each is one ParameterError here, and rcl refuses each too."""
    import rclpy
    from rclpy.context import Context

    from surround_reid_ros.core.errors import ParameterError
    from surround_reid_ros.pipeline.graph_file import load_params_yaml

    cases = {"1:\n  ros__parameters: {x: 2}\n": "'1' is no node or namespace name",
             "/ns/sensor-monitor:\n  ros__parameters: {x: 2}\n": "'sensor-monitor' is no node",
             "/ns/a:\n  ros__parameters: {x: 2}\n  other: {y: 1}\n": "holds other keys beside 'ros__parameters'",
             "/ns/a:\n  ros__parameters: {x: [1, 2.5]}\n": "parameter 'x' is a list of float, int",
             "/ns/a:\n  ros__parameters: {x: [[1, 2], [3]]}\n": "parameter 'x' is a list of list"}
    for k, (text, said) in enumerate(cases.items()):
        path = tmp_path / f"bad{k}.yaml"
        path.write_text(text)
        with pytest.raises(ParameterError, match=re.escape(said)):
            load_params_yaml(path)
        context = Context()
        with pytest.raises(Exception):  # noqa: B017 (rclpy raises its own RCLError kinds)
            rclpy.init(args=["--ros-args", "--params-file", str(path)], context=context)
        if context.ok():
            rclpy.shutdown(context=context)
