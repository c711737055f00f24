"""`surround-reid bench graph` on a tiny bag: the graph comes up in either layout, every replayed
frame is counted, what comes back is timed and the graph's processes weighed (a benchmark's
plumbing, not a timing assertion)."""

from __future__ import annotations

from pathlib import Path

import pytest

from surround_reid_ros.lab.experiments.bench_graph import bench_graph


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory) -> Path:
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    out = tmp_path_factory.mktemp("bench_graph") / "crossing"
    simulate_sequence(out, "crossing", seed=1, duration=0.5, progress=False)
    return out


def test_bench_graph_counts_times_and_weighs_both_layouts_run_alternately(tiny_bag: Path) -> None:
    from surround_reid_ros.ros.bags.bag import open_reader
    from surround_reid_ros.ros.topics import CAMERAS, image_topic

    reader = open_reader(tiny_bag)
    try:
        images = sum(c.msgcount for c in reader.connections if c.topic in {image_topic(cam) for cam in CAMERAS})
    finally:
        reader.close()
    text = bench_graph(tiny_bag, (0.5,), layouts=("one", "processes"), lockstep=True)
    layouts, ratios = text.split("one process per node over one process, run alternately")
    tables = layouts.split("whole graph, image -> global ids")[1:]
    assert len(tables) == 2
    linux = Path("/proc/self/status").exists()
    for table, layout, processes in zip(tables, ("one process", "one process per node"), (1, 6), strict=True):
        assert f"CPU only, {layout})" in table or f"GPU available to the graph, {layout})" in table
        (row,) = [line.split() for line in table.splitlines() if line.startswith("0.5x")]
        _, offered, fused, share, in_hz, out_hz, p50, p99, peak = row
        assert peak == "n/a" or float(peak) > 0
        assert int(offered) == images > 0
        assert 0 < int(fused) <= int(offered) and 0 < float(share) <= 1.0
        assert float(in_hz) > 0 and float(out_hz) > 0 and 0 < float(p50) <= float(p99)
        # in lockstep every image comes back, at the graph's own pace
        (paced,) = [line.split() for line in table.splitlines() if line.startswith("lockstep")]
        assert paced[1] == paced[2] == str(images) and paced[3] == "1.00" and float(paced[4]) > 0
        if linux:
            # the graph's processes, each with its peak: the graph alone, or the launcher and its five nodes
            (by_process,) = [line for line in table.splitlines()
                             if line.startswith("peak resident memory by process in lockstep")]
            named = dict(item.rsplit(" ", 1) for item in by_process.split(": ", 1)[1].split(", "))
            assert len(named) == processes and all(float(v) > 0 for v in named.values())
            assert abs(sum(float(v) for v in named.values()) - float(paced[-1])) <= processes  # the last run
            if processes > 1:
                assert {"launcher", "fusion", "sensor_monitor"} <= set(named)
    (row,) = [line.split() for line in ratios.splitlines() if line.startswith("0.5x")]
    assert len(row) == 6 and all(float(v) > 0 for v in row[1:5])
    assert (float(row[5]) > 1.0) if linux else row[5] == "n/a"  # five interpreters weigh more than one
    (paced,) = [line.split() for line in ratios.splitlines() if line.startswith("lockstep")]
    assert paced[1] == "1.00"


def test_bench_graph_refuses_a_missing_bag_before_starting_a_graph(tmp_path: Path) -> None:
    from surround_reid_ros.ros.bags.bag import BagError

    with pytest.raises(BagError, match="does not exist"):
        bench_graph(tmp_path / "nothing", (0.5,))
    with pytest.raises(ValueError, match="layouts are one, processes"):
        bench_graph(tmp_path, (0.5,), layouts=("threads",))
