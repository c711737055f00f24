"""Build the ``msg_defs/`` interface package (``surround_reid_msgs``) into a venv.

The ROS 2 Jazzy wheels on PyPI carry everything ``rosidl_generate_interfaces``
needs, but their exported CMake targets name the include directories of the
machine that built the wheels (``/opt/python/cp311-cp311/...``), and CMake's
generate step rejects non-existent paths. This script points those entries at
this interpreter's include directory and numpy's, then runs the ordinary
``cmake`` configure / build / install with the venv as prefix.

Usage: ``.venv/bin/python tools/build_msgs.py [--src msg_defs] [--build build/msg_defs]``
(the Makefile runs it; it only rebuilds what changed).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

_FOREIGN_INCLUDE = re.compile(r"/opt/python/cp\d+-cp\d+/[^;\"]*")


def _patch_exported_targets(prefix: Path) -> int:
    """Rewrite include paths of the wheel-builder's machine; return files changed."""
    import numpy

    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()

    def replace(match: re.Match[str]) -> str:
        path = match.group(0)
        if "numpy" in path:
            return numpy_include
        if path.rstrip("/").endswith(("include/python3.11", "include/python3")) or "/include/python" in path:
            return python_include
        return path

    changed = 0
    for export in sorted(prefix.glob("share/*/cmake/*Export.cmake")):
        text = export.read_text()
        if "/opt/python/" not in text:
            continue
        export.write_text(_FOREIGN_INCLUDE.sub(replace, text))
        changed += 1
    return changed


def _run(cmd: list[str], env: dict[str, str]) -> None:
    print("+", " ".join(cmd), flush=True)
    result = subprocess.run(cmd, env=env)
    if result.returncode != 0:
        sys.exit(f"build_msgs: command failed with exit code {result.returncode}: {' '.join(cmd)}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", type=Path, default=Path("msg_defs"), help="interface package source")
    parser.add_argument("--build", type=Path, default=Path("build/msg_defs"), help="CMake build folder")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="parallel build jobs")
    args = parser.parse_args(argv)

    prefix = Path(sys.prefix)
    if prefix == Path(sys.base_prefix):
        sys.exit("build_msgs: run this with the project's venv python (.venv/bin/python), not a system python")
    patched = _patch_exported_targets(prefix)
    if patched:
        print(f"build_msgs: pointed {patched} exported CMake target files at this machine's include dirs")

    env = dict(os.environ)
    env["CMAKE_PREFIX_PATH"] = str(prefix)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["PATH"] = f"{prefix / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    build = args.build.resolve()
    build.mkdir(parents=True, exist_ok=True)
    if not (build / "CMakeCache.txt").exists():
        _run(
            [
                "cmake",
                "-S", str(args.src.resolve()),
                "-B", str(build),
                f"-DCMAKE_INSTALL_PREFIX={prefix}",
                f"-DCMAKE_PREFIX_PATH={prefix}",
                f"-DPython3_EXECUTABLE={prefix / 'bin' / 'python'}",
                "-DBUILD_TESTING=OFF",
                "-DCMAKE_BUILD_TYPE=Release",
            ],
            env,
        )
    _run(["cmake", "--build", str(build), "--parallel", str(args.jobs)], env)
    _run(["cmake", "--install", str(build)], env)


if __name__ == "__main__":
    main()
