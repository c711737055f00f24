"""README stays true to the code: parameter tables, the topic contract, and the docs it points to."""

import re
from pathlib import Path

import pytest

from surround_reid_ros.ros.nodes.base import BASE_PARAMETERS
from surround_reid_ros.ros.nodes.registry import NODE_TYPES, resolve
from surround_reid_ros.ros.topics import CONTRACT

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


def test_every_import_is_a_declared_dependency() -> None:
    """On a ROS install the package's dependencies come from package.xml (rosdep) and the pip line
    of README's apt section: every module the package imports must be in one of them (scipy and
    matplotlib were in neither, so rosdep left the trackers without their assignment solver)."""
    import ast
    import sys

    rosdep_key = {"numpy": "python3-numpy", "cv2": "python3-opencv", "yaml": "python3-yaml",
                  "scipy": "python3-scipy", "matplotlib": "python3-matplotlib"}
    pip_name = {"torch": "torch", "rosbags": "rosbags", "mcap": "mcap", "mcap_ros2": "mcap-ros2-support"}
    imported: set[str] = set()
    for path in [*(ROOT / "surround_reid_ros").rglob("*.py"), *(ROOT / "launch").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    third_party = imported - set(sys.stdlib_module_names) - {"surround_reid_ros", "__future__"}
    declared = set(re.findall(r"<(?:exec_)?depend>([\w-]+)</", (ROOT / "package.xml").read_text()))
    apt = README.split("## On a machine with ROS 2 Jazzy from apt")[1].split("\n## ")[0]
    (pip_line,) = [line for line in apt.splitlines() if line.startswith("pip install")]
    missing = sorted(m for m in third_party
                     if not (m in pip_name and re.search(rf"\b{pip_name[m]}==", pip_line))
                     and rosdep_key.get(m, m) not in declared)
    assert missing == [], f"imported, but not in package.xml nor README's pip line: {missing}"


def test_every_message_constant_is_documented() -> None:
    """Planning reads `rule`, `state` and the rest as numbers: each constant of msg_defs/msg is in
    README's Messages section as `NAME` (value), its prefix left off."""
    section = README.split("## Messages (`msg_defs/msg`)")[1].split("\n## ")[0]
    section = re.sub(r"\s+", " ", section)
    constants = []
    for msg in sorted((ROOT / "msg_defs" / "msg").glob("*.msg")):
        constants += re.findall(r"^\w+\s+[A-Z]+_([A-Z_]+)=(\d+)", msg.read_text(), flags=re.M)
    assert len(constants) > 20
    missing = [f"`{name}` ({value}" for name, value in constants if f"`{name}` ({value}" not in section]
    assert missing == [], missing


def test_every_command_option_is_in_the_synopsis() -> None:
    """The Commands section's synopsis names every option of every command's parser (its `--help`):
    options added later had been left out of it."""
    import argparse

    from surround_reid_ros.cli import build_parser

    block = README.split("## Commands")[1].split("```bash")[1].split("```")[0]
    synopsis: dict[str, str] = {}
    command = None
    for line in block.splitlines():
        if m := re.match(r"surround-reid (\S+)", line):
            command = m.group(1)
        if command:
            synopsis[command] = synopsis.get(command, "") + " " + line
    (commands,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    missing = []
    for name, parser in commands.choices.items():
        for action in parser._actions:
            long = [o for o in action.option_strings if o.startswith("--") and o != "--help"]
            if long and not any(re.search(rf"{re.escape(o)}\b", synopsis.get(name, "")) for o in long):
                missing.append(f"{name} {long[0]}")
    assert missing == [], missing
