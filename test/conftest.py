"""Shared fixtures: an isolated DDS domain per test session, CLI runners, small bags."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent

# Keep this session's DDS traffic on this machine and away from other sessions' graphs.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(1, 100)))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(TEST_DIR), os.environ.get("PYTHONPATH")) if p)


KINDS = ("unit", "ros", "e2e")  # test/<kind>/: the marker every test there gets (pytest.ini)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        kind = Path(str(item.fspath)).parent.name
        if kind in KINDS:
            item.add_marker(getattr(pytest.mark, kind))


# The whole graph but the sensor monitor, one torch thread per node: the DDS tests' graph file.
TRACKERS_AND_FUSION = """
surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [tracker_front, tracker_left, tracker_right, fusion]
    tracker_front: {type: camera_tracker}
    tracker_left: {type: camera_tracker}
    tracker_right: {type: camera_tracker}
    fusion: {type: fusion}
/surround_reid/tracker_front: {ros__parameters: {camera: front, threads: 1}}
/surround_reid/tracker_left: {ros__parameters: {camera: left, threads: 1}}
/surround_reid/tracker_right: {ros__parameters: {camera: right, threads: 1}}
/surround_reid/fusion: {ros__parameters: {threads: 1}}
"""


def cli_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "surround_reid_ros", *map(str, args)]


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli_cmd(*args), capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(result, *fragments: str, code: int = 2) -> None:
    assert result.returncode == code, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if "error" in line]
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


class Proc:
    """A CLI command running in the background, with its output captured to files."""

    def __init__(self, tmp: Path, name: str, *args: str) -> None:
        self.out_path = tmp / f"{name}.out"
        self._out = open(self.out_path, "w")  # noqa: SIM115 (closed in stop/kill)
        self.popen = subprocess.Popen(cli_cmd(*args), stdout=self._out, stderr=subprocess.STDOUT, text=True)

    def wait_for(self, text: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{text!r} not seen; output:\n{self.output()}")

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout=timeout)
        finally:
            self._out.close()

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait()
        self._out.close()


@pytest.fixture
def background(tmp_path: Path) -> Iterator:
    procs: list[Proc] = []

    def start(name: str, *args: str) -> Proc:
        proc = Proc(tmp_path, name, *args)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.kill()


@pytest.fixture(scope="session")
def pattern_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s, 3-camera, 30 fps bag in the topic contract (small images)."""
    from surround_reid_ros.ros.bags.pattern_bag import write_pattern_bag

    path = tmp_path_factory.mktemp("bags") / "pattern"
    write_pattern_bag(path, duration_s=2.0, fps=30.0, size=(320, 240), seed=1)
    return path
