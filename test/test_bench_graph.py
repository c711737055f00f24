"""`surround-reid bench graph` on a tiny bag: the graph comes up in either layout, every replayed
frame is counted, and what comes back is timed (a benchmark's plumbing, not a timing assertion)."""

from __future__ import annotations

from pathlib import Path

import pytest

from surround_reid_ros.runtime.bench_graph import bench_graph


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory) -> Path:
    from surround_reid_ros.simulation.sequence import simulate_sequence

    out = tmp_path_factory.mktemp("bench_graph") / "crossing"
    simulate_sequence(out, "crossing", seed=1, duration=0.5, progress=False)
    return out


@pytest.mark.parametrize("processes", [False, True], ids=["one process", "one process per node"])
def test_bench_graph_counts_and_times_the_frames_of_each_layout(tiny_bag: Path, processes: bool) -> None:
    from surround_reid_ros.io.bag import open_reader
    from surround_reid_ros.io.topics import CAMERAS, image_topic

    reader = open_reader(tiny_bag)
    try:
        images = sum(c.msgcount for c in reader.connections if c.topic in {image_topic(cam) for cam in CAMERAS})
    finally:
        reader.close()
    text = bench_graph(tiny_bag, (0.5,), processes=processes)
    layout = "one process per node" if processes else "one process"
    assert f"CPU only, {layout})" in text or f"GPU available to the graph, {layout})" in text
    (row,) = [line.split() for line in text.splitlines() if line.startswith("0.5x")]
    _, offered, fused, share, in_hz, out_hz, p50, p99 = row
    assert int(offered) == images > 0
    assert 0 < int(fused) <= int(offered) and 0 < float(share) <= 1.0
    assert float(in_hz) > 0 and float(out_hz) > 0 and 0 < float(p50) <= float(p99)
