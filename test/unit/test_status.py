"""`surround-reid status`'s report from what it heard (runtime.status), without DDS: statuses of
two graphs whose nodes share names stay apart by process, another package's odd statuses print
as they came, one per line."""

from __future__ import annotations

from pathlib import Path

import pytest

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.ros.runtime.status import GraphStatus, LiveStatus, check_json_path, format_status


def _status(name: str, level: int, message: str, source: str, **values: str) -> LiveStatus:
    return LiveStatus(name, level, message, name.split(": ")[0], dict(values), 0.1, source)


def test_two_graphs_with_one_node_name_are_reported_apart_by_process() -> None:
    heard = GraphStatus("7", 2.6, graph_nodes=["/surround_reid/fusion", "/surround_reid/fusion", "/player"],
                        diagnostics_publishers=["/surround_reid/fusion"])
    for s in (_status("/surround_reid/fusion: process", 0, "pid 11", "11", pid="11", rss_mib="400.2"),
              _status("/surround_reid/fusion: input /surround_reid/left/tracklets", 1, "silent for 3.0 s", "11",
                      rate_hz="0.000"),
              _status("/surround_reid/fusion: process", 0, "pid 22", "22", pid="22", rss_mib="390.0"),
              _status("/surround_reid/fusion: input /surround_reid/left/tracklets", 0, "ok", "22", rate_hz="10.000")):
        heard.statuses[(s.source, s.name)] = s
    text = format_status(heard)
    assert "2 node(s) reporting, worst level WARN" in text
    assert "several processes report nodes of one name (two graphs on this domain and namespace?): " \
           "/surround_reid/fusion (pids 11, 22)" in text
    assert "/surround_reid/fusion [11]  WARN    11  400  WARN 1 input: silent for 3.0 s" in text, text
    assert "/surround_reid/fusion [22]  OK      22  390  ok" in text, text
    assert "in the graph without /diagnostics: /player" in text
    assert heard.to_json()["reported_from_several_processes"] == {"/surround_reid/fusion": ["11", "22"]}


def test_another_packages_odd_statuses_print_on_one_line_each() -> None:
    heard = GraphStatus("7", 2.5)
    for s in (_status("/x: process", 7, "line one\nline two", "", rss_mib="lots", pid="abc"),
              _status("battery", 0, "m" * 10_000, "")):
        heard.statuses[(s.source, s.name)] = s
    text = format_status(heard, every=True)
    assert "worst level level 7" in text and "line one / line two" in text and "lots" in text
    assert max(len(line) for line in text.splitlines()) < 400  # a 10,000-character message is cut
    assert format_status(GraphStatus("7", 5.0)).endswith("5.0 s of /diagnostics: no node reporting\n")


def test_a_json_path_that_cannot_be_written_is_refused_before_listening(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="that is a folder"):
        check_json_path(tmp_path)
    with pytest.raises(UserError, match="does not exist"):
        check_json_path(tmp_path / "no" / "s.json")
    assert check_json_path(tmp_path / "s.json") == tmp_path / "s.json"


def test_a_process_that_stopped_sending_within_the_window_is_no_second_graph() -> None:
    """A node restarted while status listened: its old process's statuses are the window's oldest;
    it is shown as stopped, not as another graph."""
    heard = GraphStatus("7", 10.0)
    old = LiveStatus("/m: process", 0, "pid 1", "/m", {"pid": "1"}, 8.0, "1")
    new = LiveStatus("/m: process", 0, "pid 2", "/m", {"pid": "2"}, 0.2, "2")
    for s in (old, new):
        heard.statuses[(s.source, s.name)] = s
    text = format_status(heard)
    assert heard.namesakes() == {} and "two graphs" not in text
    assert "/m [1]  OK       1       (stopped sending 8 s before the end)" in text, text


def test_inputs_that_say_the_same_but_their_numbers_are_one_line() -> None:
    heard = GraphStatus("7", 2.5)
    for k, age in enumerate(("32.8", "32.9", "33.0")):
        s = _status(f"/m: input /cam{k}", 1, f"silent for {age} s", "1")
        heard.statuses[(s.source, s.name)] = s
    assert "WARN 3 inputs: silent for 32.8 s (or so)" in format_status(heard)


def test_a_slow_diagnostics_period_and_a_player_of_diagnostics_are_not_stale() -> None:
    """The audit: a monitor with diagnostics_period 5 s read as 'stopped sending' (STALE, exit 2)
    whenever the window ended 3 s after its last message; a player of a bag holding /diagnostics
    publishes statuses named after other nodes, and was a STALE row. Neither is now; a node that
    really went quiet, for more than twice its period, still is."""
    heard = GraphStatus("7", 9.0, diagnostics_publishers=["/m", "/surround_reid_player"])
    slow = LiveStatus("/m: process", 0, "pid 3", "/m", {"pid": "3", "diagnostics_period_s": "5.000"}, 4.0, "3")
    heard.statuses[(slow.source, slow.name)] = slow
    assert heard.not_heard() == [] and heard.stopped() == [] and heard.worst() == 0
    assert "stopped sending" not in format_status(heard)
    gone = LiveStatus("/m: process", 0, "pid 3", "/m", {"pid": "3", "diagnostics_period_s": "1.000"}, 4.0, "3")
    heard.statuses[(gone.source, gone.name)] = gone
    assert heard.stopped() == [("/m", "3")] and heard.worst() == 3
