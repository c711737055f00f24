"""README stays true to the code: parameter tables, the topic contract, and the docs it points to."""

import re
from pathlib import Path

import pytest

from surround_reid_ros.io.topics import CONTRACT
from surround_reid_ros.nodes.base import BASE_PARAMETERS
from surround_reid_ros.nodes.registry import NODE_TYPES, resolve

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


@pytest.mark.parametrize("node_type", sorted(NODE_TYPES))
def test_every_parameter_is_documented(node_type: str) -> None:
    for spec in BASE_PARAMETERS + resolve(node_type).PARAMETERS:
        assert spec.doc_row() in README, f"README lacks or has a stale row for {node_type}.{spec.name}"


def test_every_contract_topic_is_documented() -> None:
    for spec in CONTRACT:
        name = spec.pattern.replace("{cam}", "{front,left,right}" if "image" in spec.pattern else "{cam}")
        assert f"`{name}`" in README, spec.pattern
        assert spec.msgtype.replace("/msg/", "/") in README, spec.msgtype


def test_every_docs_page_named_is_there_and_named() -> None:
    named = set(re.findall(r"docs/[\w-]+\.md", README))
    assert named, "README names no docs/ page"
    assert sorted(p for p in named if not (ROOT / p).is_file()) == []
    assert {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")} <= named  # no page the README never names
