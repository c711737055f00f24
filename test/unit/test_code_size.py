"""Functions short enough to read at once, files of one concern: no function over 80 lines in core,
pipeline or ros, and no module over 500 lines outside lab (the laboratory's experiments may run long)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "surround_reid_ros"
MAX_FUNCTION_LINES = 80
MAX_FILE_LINES = 500


def long_functions(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    return [f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for node in ast.walk(tree) if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]


def test_no_long_function_in_core_pipeline_or_ros() -> None:
    found = [f for layer in ("core", "pipeline", "ros") for path in sorted((PACKAGE / layer).rglob("*.py"))
             for f in long_functions(path)]
    assert found == []


def test_no_long_file_outside_lab() -> None:
    found = [f"{p.relative_to(PACKAGE)} ({n} lines)" for p in sorted(PACKAGE.rglob("*.py"))
             if p.relative_to(PACKAGE).parts[0] != "lab" and (n := len(p.read_text().splitlines())) > MAX_FILE_LINES]
    assert found == []


def test_the_checks_see_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "long.py").write_text(f"def long():\n{body}\n")
    global PACKAGE
    saved, PACKAGE = PACKAGE, tmp_path
    try:
        assert long_functions(tmp_path / "long.py") == [f"long.py:1 long ({MAX_FUNCTION_LINES + 1} lines)"]
    finally:
        PACKAGE = saved
