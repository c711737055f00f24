"""What a recorded /diagnostics says: each status's last values, and the graph's memory over a run.

Every node publishes a ``<node>: process`` status (``nodes.base``) with its pid and resident
memory; read back from a bag, it gives each process's memory over the drive, so a leak shows as a
slope that a replay of a long drive can measure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surround_reid_ros.ros import diagnostic_names as diag
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
from surround_reid_ros.ros.diagnostic_names import INPUT_INFIX, PEAK_RSS_MIB, PID, PROCESS_SUFFIX, RSS_MIB
from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC


@dataclass(frozen=True)
class StatusSample:
    """One status of one recorded /diagnostics message."""

    t_ns: int  # the message's recording time
    name: str
    values: dict[str, str]  # its key-values, with its ``_message`` and ``_level``


def read_diagnostics(bag: Path) -> list[StatusSample]:
    """Every status of the bag's /diagnostics, in recording order (the bag read once, for
    ``last_statuses`` and ``memory_over_time`` alike)."""
    out = []
    reader = open_reader(bag)
    try:
        for raw in iter_raw(reader, [DIAGNOSTICS_TOPIC]):
            for status in ts.deserialize(raw.data, raw.msgtype).status:
                values = {kv.key: kv.value for kv in status.values}
                values["_message"] = status.message
                values["_level"] = str(int(status.level[0]) if hasattr(status.level, "__len__") else status.level)
                out.append(StatusSample(raw.timestamp_ns, status.name, values))
    finally:
        reader.close()
    return out


def last_statuses(samples: list[StatusSample]) -> dict[str, dict[str, str]]:
    """Each status name's last values, with its ``_message`` and ``_level``."""
    return {s.name: s.values for s in samples}


@dataclass
class ProcessMemorySeries:
    """One process of the graph over a recording: which nodes it runs, resident MiB per sample."""

    pid: int
    nodes: list[str] = field(default_factory=list)
    t_s: list[float] = field(default_factory=list)  # recording time since the first sample of any process
    rss_mib: list[float] = field(default_factory=list)
    peak_mib: float = 0.0

    def to_dict(self) -> dict:
        growth = self.growth_mib_per_min()
        return {"nodes": self.nodes, "seconds": self.t_s[-1] - self.t_s[0], "first_mib": self.rss_mib[0],
                "last_mib": self.rss_mib[-1], "peak_mib": self.peak_mib,
                "growth_mib_per_min": None if np.isnan(growth) else growth}

    def growth_mib_per_min(self, skip: float = 0.5, min_span_s: float = 120.0) -> float:
        """The slope of a line through the samples after the first ``skip`` of the run (the
        start-up: models load, tracks and buffers fill as the first vehicles come), MiB per
        minute; NaN where those samples span less than ``min_span_s`` (a short run's slope is
        its start-up, not a leak) or are fewer than 4."""
        t, rss = np.asarray(self.t_s), np.asarray(self.rss_mib)
        keep = t >= t[0] + skip * (t[-1] - t[0]) if len(t) else np.zeros(0, bool)
        if keep.sum() < 4 or np.ptp(t[keep]) < min_span_s:
            return float("nan")
        return float(np.polyfit(t[keep] / 60.0, rss[keep], 1)[0])


def memory_over_time(samples: list[StatusSample]) -> dict[int, ProcessMemorySeries]:
    """Each process's resident memory over a recorded run, from the nodes' process statuses
    (a process running several nodes is sampled once per node's status; one sample per message)."""
    series: dict[int, ProcessMemorySeries] = {}
    t0 = None
    for sample in samples:
        values = sample.values
        if not sample.name.endswith(PROCESS_SUFFIX) or PID not in values or RSS_MIB not in values:
            continue
        t0 = sample.t_ns if t0 is None else t0
        s = series.setdefault(int(values[PID]), ProcessMemorySeries(int(values[PID])))
        node = sample.name.removesuffix(PROCESS_SUFFIX)
        if node not in s.nodes:
            s.nodes.append(node)
        s.t_s.append((sample.t_ns - t0) / 1e9)
        s.rss_mib.append(float(values[RSS_MIB]))
        s.peak_mib = max(s.peak_mib, float(values.get(PEAK_RSS_MIB, values[RSS_MIB])))
    return series


def format_memory(series: dict[int, ProcessMemorySeries]) -> str:
    """A table: per process its nodes, resident MiB at the start, the middle and the end, its
    peak, and the growth over the second half of the run in MiB per minute (n/a: too short)."""
    from surround_reid_ros.core.text import format_table

    rows = []
    for s in series.values():
        mid, growth = s.rss_mib[len(s.rss_mib) // 2], s.growth_mib_per_min()
        rows.append([", ".join(n.rsplit("/", 1)[-1] for n in s.nodes), str(s.pid), f"{s.t_s[-1] - s.t_s[0]:.0f}",
                     f"{s.rss_mib[0]:.0f}", f"{mid:.0f}", f"{s.rss_mib[-1]:.0f}", f"{s.peak_mib:.0f}",
                     "n/a" if np.isnan(growth) else f"{growth:+.1f}"])
    return format_table(["nodes", "pid", "seconds", "MiB first", "middle", "last", "peak", "MiB/min, second half"],
                        rows, "the graph's processes over the recording (resident memory, from /diagnostics)")


def format_inputs(statuses: dict[str, dict[str, str]]) -> str:
    """A table of every node's inputs as last reported (``last_statuses``): messages received,
    processed, dropped, lost by the middleware and missing between stamps, and the status."""
    from surround_reid_ros.core.text import format_table

    rows = []
    for name, v in sorted(statuses.items()):
        if INPUT_INFIX not in name:
            continue
        node, topic = name.split(INPUT_INFIX, 1)
        rows.append([node.rsplit("/", 1)[-1], topic] + [v.get(k, "?") for k in (diag.RECEIVED, diag.PROCESSED,
                                                                                 diag.DROPPED, diag.LOST, diag.MISSING)]
                    + [v.get("_message", "")])
    if not rows:
        return ""
    return format_table(["node", "input", "received", "processed", "dropped", "lost", "missing", "last status"],
                        rows, "the nodes' inputs as they last reported them (/diagnostics)")


def plot_memory(series: dict[int, ProcessMemorySeries], path: str | Path) -> Path:
    """Each process's resident memory over the recording, one line per process, as a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 3.5), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for s in series.values():
        label = ", ".join(n.rsplit("/", 1)[-1] for n in s.nodes) if len(s.nodes) < 3 else f"{len(s.nodes)} nodes"
        axes.plot(s.t_s, s.rss_mib, label=f"pid {s.pid}: {label}")
    axes.set_xlabel("seconds into the recording")
    axes.set_ylabel("resident MiB")
    axes.set_ylim(bottom=0)
    axes.set_title("the graph's processes over the recording (from /diagnostics)")
    axes.legend(loc="lower right", fontsize="small")
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path
