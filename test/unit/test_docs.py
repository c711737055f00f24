"""The docs stay true to the code: parameter tables, the topic contract, the messages, the commands,
and every page under docs/ reachable from README."""

import re
from pathlib import Path

import pytest

from surround_reid_ros.ros.nodes import schema
from surround_reid_ros.ros.nodes.base import BASE_PARAMETERS
from surround_reid_ros.ros.nodes.registry import NODE_TYPES, resolve
from surround_reid_ros.ros.topics import CONTRACT

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
PLATFORM = (ROOT / "docs" / "design" / "platform.md").read_text()  # the messages' section
COMMANDS = (ROOT / "docs" / "commands.md").read_text()  # the commands' synopsis
RESULTS_INDEX = ROOT / "docs" / "results" / "README.md"
TABLE_HEADER = schema.TABLE_HEADER + "\n"


def generated_block(text: str, name: str) -> str:
    """The text between README's `<!-- BEGIN GENERATED name -->` and `<!-- END GENERATED name -->`
    (the blocks a script regenerates from the code)."""
    begin, end = f"<!-- BEGIN GENERATED {name} -->\n", f"<!-- END GENERATED {name} -->"
    assert text.count(begin) == 1 and text.count(end) == 1, f"README lacks the generated block {name}"
    block = text.split(begin)[1].split(end)[0]
    assert end not in block and "<!-- BEGIN GENERATED" not in block, f"generated block {name} is not closed"
    return block


@pytest.mark.parametrize("node_type", sorted(NODE_TYPES))
def test_every_parameter_is_documented(node_type: str) -> None:
    """Each node's rows, as `ParamSpec.doc_row()` prints them, in its own generated table; the
    parameters every node has in the `params:base` table."""
    for name, specs in (("base", BASE_PARAMETERS), (node_type, resolve(node_type).PARAMETERS)):
        block = generated_block(README, f"params:{name}")
        assert block.startswith(TABLE_HEADER), f"params:{name} does not start with the table's header"
        for spec in specs:
            assert spec.doc_row() in block, f"README lacks or has a stale row for {node_type}.{spec.name}"


def test_every_parameter_table_row_is_a_parameter() -> None:
    """No row in a generated table for a parameter the node no longer has (a rename leaves one)."""
    for name, specs in [("base", BASE_PARAMETERS)] + [(t, resolve(t).PARAMETERS) for t in sorted(NODE_TYPES)]:
        rows = [line for line in generated_block(README, f"params:{name}").splitlines()[2:] if line.strip()]
        assert sorted(rows) == sorted(spec.doc_row() for spec in specs), f"params:{name} has rows of no parameter"


def test_the_generated_files_are_what_the_declarations_make() -> None:
    """README's generated blocks (tables, topics, graph), params/defaults and params/schema are
    `surround-reid params --write`'s output for the code as it is."""
    stale = [str(path.relative_to(ROOT)) for path in schema.stale_files(ROOT)]
    assert stale == [], f"run `surround-reid params --write`: {stale}"


@pytest.mark.parametrize("node_type", sorted(NODE_TYPES))
def test_every_node_lists_its_topics(node_type: str) -> None:
    block = generated_block(README, f"topics:{node_type}")
    for pattern in (*resolve(node_type).INPUTS, *resolve(node_type).OUTPUTS, "/diagnostics"):
        assert f"`{pattern}`" in block, f"README's {node_type} section does not name {pattern}"


def test_graph_block_is_a_mermaid_flowchart_of_the_graph() -> None:
    block = generated_block(README, "graph")
    assert block.lstrip().startswith("```mermaid\nflowchart"), "the graph block is not a mermaid flowchart"
    for name in [*sorted(NODE_TYPES), "/surround_reid/global_ids", "/surround_reid/markers", "/diagnostics"]:
        assert name in block, f"the graph block does not show {name}"


def test_every_contract_topic_is_documented() -> None:
    """Each topic of the contract is a row of README's contract table, with its type."""
    table = README.split("| topic | type | QoS | |\n")[1].split("\n\n")[0]
    rows = {row.split(" | ")[0].strip("| `"): row.split(" | ")[1] for row in table.splitlines()[1:]}
    assert len(rows) == len(CONTRACT), f"the contract table has {len(rows)} rows, the contract {len(CONTRACT)}"
    for spec in CONTRACT:
        name = spec.pattern.replace("{cam}", "{front,left,right}" if "image" in spec.pattern else "{cam}")
        assert name in rows, spec.pattern
        assert spec.msgtype.replace("/msg/", "/") in rows[name], spec.msgtype


def _links(path: Path) -> set[Path]:
    """The files under docs/ that a page names, as markdown links or as plain `docs/...md` paths."""
    text = path.read_text()
    targets = {m.split("#")[0] for m in re.findall(r"\]\(([^)\s]+)\)", text)}
    named = {(path.parent / t).resolve() for t in targets if t and "://" not in t}
    named |= {(ROOT / p).resolve() for p in re.findall(r"docs/[\w/-]+\.md", text)}
    return {p for p in named if p.suffix == ".md"}


def test_every_docs_page_named_is_there() -> None:
    """Every page that README, tools/README.md or a page under docs/ links to exists (a page moved
    leaves its links behind)."""
    pages = [ROOT / "README.md", ROOT / "tools" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    assert len(pages) > 3
    missing = sorted(f"{page.relative_to(ROOT)} -> {link}" for page in pages for link in _links(page)
                     if not link.is_file())
    assert missing == [], missing


def test_every_docs_page_is_reachable() -> None:
    """Every page under docs/ is named from README, or, for a results file, from the results index."""
    from_readme = _links(ROOT / "README.md")
    assert RESULTS_INDEX.resolve() in from_readme, "README does not name docs/results/README.md"
    from_index = _links(RESULTS_INDEX)
    pages = {p.resolve() for p in (ROOT / "docs").rglob("*.md")}
    results = {p for p in pages if p.parent == RESULTS_INDEX.parent.resolve() and p != RESULTS_INDEX.resolve()}
    assert results, "docs/results/ holds no results file"
    unreached = sorted(str(p.relative_to(ROOT)) for p in pages - from_readme - (from_index & results))
    assert unreached == [], f"pages under docs/ that README (or the results index) never names: {unreached}"
    for page in results:
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}-[a-z0-9-]+\.md", page.name), f"not named YYYY-MM-DD-topic: {page.name}"


def test_every_import_is_a_declared_dependency() -> None:
    """On a ROS install the package's dependencies come from package.xml (rosdep) and the pip line
    of README's apt section: every module the package imports must be in one of them (scipy and
    matplotlib were in neither, so rosdep left the trackers without their assignment solver)."""
    import ast
    import sys

    rosdep_key = {"numpy": "python3-numpy", "cv2": "python3-opencv", "yaml": "python3-yaml",
                  "scipy": "python3-scipy", "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm"}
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
    apt = README.split("### On a machine with ROS 2 Jazzy from apt")[1].split("\n#")[0]
    (pip_line,) = [line for line in apt.splitlines() if line.startswith("pip install")]
    missing = sorted(m for m in third_party
                     if not (m in pip_name and re.search(rf"\b{pip_name[m]}==", pip_line))
                     and rosdep_key.get(m, m) not in declared)
    assert missing == [], f"imported, but not in package.xml nor README's pip line: {missing}"


def test_every_message_constant_is_documented() -> None:
    """Planning reads `rule`, `state` and the rest as numbers: each constant of msg_defs/msg is in
    the Messages section of docs/design/platform.md (which README links) as `NAME` (value), its
    prefix left off."""
    assert "docs/design/platform.md#messages-msg_defsmsg" in README, "README does not link the messages"
    section = PLATFORM.split("## Messages (`msg_defs/msg`)")[1].split("\n## ")[0]
    section = re.sub(r"\s+", " ", section)
    constants = []
    for msg in sorted((ROOT / "msg_defs" / "msg").glob("*.msg")):
        constants += re.findall(r"^\w+\s+[A-Z]+_([A-Z_]+)=(\d+)", msg.read_text(), flags=re.M)
    assert len(constants) > 20
    missing = [f"`{name}` ({value}" for name, value in constants if f"`{name}` ({value}" not in section]
    assert missing == [], missing


def test_every_command_option_is_in_the_synopsis() -> None:
    """The synopsis of docs/commands.md names every option of every command's parser (its `--help`):
    options added later had been left out of it. README's table of commands names every command."""
    import argparse

    from surround_reid_ros.cli import build_parser

    block = COMMANDS.split("## Synopsis")[1].split("```bash")[1].split("```")[0]
    synopsis: dict[str, str] = {}
    command = None
    for line in block.splitlines():
        if m := re.match(r"surround-reid (\S+)", line):
            command = m.group(1)
        if command:
            synopsis[command] = synopsis.get(command, "") + " " + line
    (commands,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert sorted(synopsis) == sorted(commands.choices), "the synopsis and the parser name other commands"
    missing = []
    for name, parser in commands.choices.items():
        for action in parser._actions:
            long = [o for o in action.option_strings if o.startswith("--") and o != "--help"]
            if long and not any(re.search(rf"{re.escape(o)}\b", synopsis.get(name, "")) for o in long):
                missing.append(f"{name} {long[0]}")
    assert missing == [], missing
    table = README.split("### Commands")[1].split("\n## ")[0]
    assert sorted(c for c in commands.choices if f"`{c}`" not in table) == [], "README's table of commands lacks some"


def test_readme_is_short_enough_to_read() -> None:
    """README is for users (at most 350 lines); design and measurements live under docs/."""
    assert len(README.splitlines()) <= 350
