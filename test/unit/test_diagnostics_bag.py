"""io.diagnostics on a recorded /diagnostics: each process's memory over the run, its growth after
start-up (what shows a leak), and each status's last values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.lab.evaluation.diagnostics import (
    format_inputs,
    format_memory,
    last_statuses,
    memory_over_time,
    plot_memory,
    read_diagnostics,
)
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter
from surround_reid_ros.ros.bags.messages import header

T = ts.typestore().types
DIAG = "diagnostic_msgs/msg/DiagnosticArray"


def _status(name: str, message: str, **values: object):
    kvs = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=str(v)) for k, v in values.items()]
    return T["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name=name, message=message, hardware_id=name,
                                                      values=kvs)


def _write(path: Path, minutes: float = 5.0) -> None:
    """Two processes, a status a second each: one holds 300 MiB after a start-up climb, the
    other grows 5 MiB a minute throughout; plus a status that is not a process's."""
    with BagWriter(path) as bag:
        bag.add_topic("/diagnostics", DIAG)
        for k in range(int(minutes * 60)):
            t_ns = 1_000_000_000 * (1000 + k)
            steady = 300.0 if k >= 30 else 100.0 + 200.0 * k / 30
            growing = 200.0 + 5.0 * k / 60
            statuses = [_status("/g/tracker_front: process", "", pid=11, rss_mib=steady, peak_rss_mib=300.0),
                        _status("/g/tracker_front: input /cameras/front/image/compressed", "ok", received=k + 1,
                                processed=k, dropped=1, lost=0, missing=2 * k),
                        _status("/g/fusion: process", "", pid=12, rss_mib=growing, peak_rss_mib=growing),
                        _status("/g/fusion: fusion", f"frame {k}", frames_fused=k)]
            if k % 2:  # a second node in the first process
                statuses.append(_status("/g/tracker_left: process", "", pid=11, rss_mib=steady, peak_rss_mib=300.0))
            bag.write("/diagnostics", t_ns, T[DIAG](header=header(t_ns, ""), status=statuses))


def test_memory_over_time_tells_a_steady_process_from_a_growing_one(tmp_path: Path) -> None:
    _write(tmp_path / "run")
    series = memory_over_time(read_diagnostics(tmp_path / "run"))
    assert set(series) == {11, 12}
    steady, growing = series[11], series[12]
    assert steady.nodes == ["/g/tracker_front", "/g/tracker_left"] and growing.nodes == ["/g/fusion"]
    assert steady.rss_mib[0] == pytest.approx(100.0) and steady.peak_mib == 300.0
    assert abs(steady.growth_mib_per_min()) < 0.1  # the start-up climb is left out
    assert np.isnan(steady.growth_mib_per_min(min_span_s=200))  # too short a second half to tell
    assert growing.growth_mib_per_min() == pytest.approx(5.0, rel=0.02)
    assert growing.t_s[-1] == pytest.approx(299.0)
    table = format_memory(series)
    assert "tracker_front, tracker_left" in table and "+5.0" in table
    assert growing.to_dict()["growth_mib_per_min"] == pytest.approx(5.0, rel=0.02)
    png = plot_memory(series, tmp_path / "memory.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    statuses = last_statuses(read_diagnostics(tmp_path / "run"))
    assert statuses["/g/fusion: fusion"]["frames_fused"] == "299"
    (row,) = [line.split() for line in format_inputs(statuses).splitlines() if line.startswith("tracker_front")]
    assert row == ["tracker_front", "/cameras/front/image/compressed", "300", "299", "1", "0", "598", "ok"]


def test_a_short_or_process_less_recording_reads_as_no_growth(tmp_path: Path) -> None:
    _write(tmp_path / "short", minutes=3 / 60)
    series = memory_over_time(read_diagnostics(tmp_path / "short"))
    assert series[12].to_dict()["growth_mib_per_min"] is None  # 3 samples: no slope to tell
    assert format_memory(series).splitlines()[-1].endswith("n/a")
    with BagWriter(tmp_path / "none") as bag:
        bag.add_topic("/diagnostics", DIAG)
        bag.write("/diagnostics", 1, T[DIAG](header=header(1, ""), status=[_status("/g/x: input", "ok")]))
    assert memory_over_time(read_diagnostics(tmp_path / "none")) == {}
    assert format_inputs({"/g/x: fusion": {"frames": "1"}}) == ""
