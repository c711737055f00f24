"""ros.memory, what the benchmarks' memory columns read: a block's peak, reset between blocks,
and the processes of a graph."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.ros.memory import MIB, PeakMemory, mib, process_memory, process_name, process_tree

pytestmark = pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux /proc")


def test_a_block_reads_the_memory_it_touched_and_the_next_block_starts_again() -> None:
    with PeakMemory() as big:
        block = np.ones(64 * MIB // 8)  # 64 MiB, every page written
        del block
    with PeakMemory() as small:
        block = np.ones(MIB // 8)
        del block
    assert big.increase is not None and small.increase is not None
    assert big.increase >= 60 * MIB  # the peak, though the array was freed inside the block
    assert small.increase < 16 * MIB  # the reset: the first block's peak is not read again


def test_the_process_tree_names_node_processes_by_their_name() -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)", "--name", "camera_tracker_left"])
    try:
        assert child.pid in process_tree(os.getpid())
        assert process_name(child.pid) == "camera_tracker_left"
        memory = process_memory(child.pid)
        assert memory is not None and 0 < memory.rss <= memory.peak
    finally:
        child.kill()
        child.wait()
    assert process_memory(child.pid) is None  # reaped: nothing to read, not a crash
    assert mib(None) == "n/a" and mib(3 * MIB, 1) == "3.0"
