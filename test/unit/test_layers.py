"""The package's layers (.importlinter): core < pipeline < ros < lab < cli, no rclpy below ros, no
import cycles. The rules are checked on the package, and shown to catch each kind of break on a
small package made for the purpose."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / ".importlinter"
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def lint_imports(cwd: Path, config: Path, pythonpath: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run([str(LINT_IMPORTS), "--config", str(config), "--no-cache", "--no-logo"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_package_keeps_its_layers() -> None:
    result = lint_imports(ROOT, CONFIG, ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3 kept, 0 broken" in result.stdout


def make_package(root: Path, modules: dict[str, str]) -> None:
    """A package ``layered`` with the five layers and the given modules' text."""
    for layer in ("", "core", "pipeline", "ros", "lab", "cli"):
        folder = root / "layered" / layer
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "__init__.py").write_text("")
    for name, text in modules.items():
        (root / "layered" / f"{name.replace('.', '/')}.py").write_text(text)


BREAKS = {
    "lab into core": ({"core.algo": "from layered.lab import sim\n", "lab.sim": "X = 1\n"},
                      "layered.core is not allowed to import layered.lab"),
    "ros into pipeline": ({"pipeline.glue": "import layered.ros.node\n", "ros.node": "X = 1\n"},
                          "layered.pipeline is not allowed to import layered.ros"),
    "rclpy into core": ({"core.algo": "import rclpy\n"}, "layered.core is not allowed to import rclpy"),
    "a cycle in core": ({"core.a": "from layered.core import b\n", "core.b": "from layered.core import a\n"},
                        "No cycles are allowed in layered.core"),
}


@pytest.mark.parametrize("case", sorted(BREAKS))
def test_the_rules_catch_a_break(tmp_path: Path, case: str) -> None:
    modules, expected = BREAKS[case]
    make_package(tmp_path, modules)
    config = tmp_path / ".importlinter"
    config.write_text(CONFIG.read_text().replace("surround_reid_ros", "layered"))
    result = lint_imports(tmp_path, config, tmp_path)
    assert result.returncode != 0, result.stdout
    assert expected in " ".join(result.stdout.split()), result.stdout


def test_a_clean_package_passes_the_same_rules(tmp_path: Path) -> None:
    """The fixture itself is not what breaks: with imports that go down only, every rule holds."""
    make_package(tmp_path, {"core.algo": "X = 1\n", "pipeline.glue": "from layered.core import algo\n",
                            "ros.node": "from layered.pipeline import glue\n", "lab.sim": "import layered.ros.node\n",
                            "cli.main": "from layered.lab import sim\n"})
    config = tmp_path / ".importlinter"
    config.write_text(CONFIG.read_text().replace("surround_reid_ros", "layered"))
    result = lint_imports(tmp_path, config, tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
