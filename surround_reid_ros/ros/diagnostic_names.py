"""Names in this package's /diagnostics: what the nodes write and `status`, `eval` and the demo
read, in one place. A node's statuses are named '<node fully qualified name>: <what>'."""

from __future__ import annotations

PROCESS_SUFFIX = ": process"  # '<node>: process': pid, memory, CPU time
INPUT_INFIX = ": input "  # '<node>: input <topic>': one per subscribed input

# keys of the process status
PID = "pid"
CPU_S = "cpu_s"
UPTIME_S = "uptime_s"
DIAGNOSTICS_PERIOD_S = "diagnostics_period_s"
RSS_MIB = "rss_mib"
PEAK_RSS_MIB = "peak_rss_mib"
NODES_OF_THIS_NAME = "nodes_of_this_name"

# keys of an input status
RECEIVED = "received"
PROCESSED = "processed"
DROPPED = "dropped"
LOST = "lost"  # by the middleware (sequence gaps)
MISSING = "missing"  # between header stamps of the input's own period
RATE_HZ = "rate_hz"
LATENCY_MS_MEAN = "latency_ms_mean"
PUBLISHERS = "publishers"  # publishers the input has matched


def process_status_name(node: str) -> str:
    return f"{node}{PROCESS_SUFFIX}"


def input_status_name(node: str, topic: str) -> str:
    return f"{node}{INPUT_INFIX}{topic}"
