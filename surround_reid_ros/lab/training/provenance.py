"""Where a trained model came from: the command, the commit and the machine of its run, so the
config.json shipped beside a model's weights says how to reproduce them."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import torch


def provenance(device: torch.device) -> dict:
    """The command, the commit and the machine of a run, for its config.json."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                                cwd=Path(__file__).parent).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True, timeout=10,
                               cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, ""
    entry = sys.argv and sys.argv[0].endswith(("__main__.py", "surround-reid"))  # the command, however started
    argv = ["surround-reid", *sys.argv[1:]] if entry else sys.argv
    return {"command": " ".join(argv), "commit": commit, "working_tree_dirty": bool(dirty),
            "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, {platform.system()}, "
                       f"torch {torch.__version__}, device {device}"}
