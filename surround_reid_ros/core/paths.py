"""Where the package's shared files (params/, launch/, msg definitions) live.

Installed packages keep them under ``<prefix>/share/<package>`` (ament layout);
an editable checkout keeps them in the repository. Both are looked up here so
that every caller agrees.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "surround_reid_ros"
MSG_PACKAGE = "surround_reid_msgs"
_REPO_ROOT = Path(__file__).resolve().parents[2]


def _prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return prefixes


def repo_root() -> Path | None:
    """The source checkout this module runs from, if it is one."""
    return _REPO_ROOT if (_REPO_ROOT / "msg_defs").is_dir() else None


def share_dir() -> Path:
    """The package's share directory (repository root in a source checkout)."""
    root = repo_root()
    if root is not None:
        return root
    for prefix in _prefixes():
        candidate = prefix / "share" / PACKAGE
        if (candidate / "package.xml").exists():
            return candidate
    raise FileNotFoundError(f"cannot find share/{PACKAGE}; is the package installed?")


def params_dir() -> Path:
    return share_dir() / "params"


def default_params_file() -> Path:
    return params_dir() / "graph.yaml"


def msg_dirs() -> list[Path]:
    """Folders holding surround_reid_msgs .msg files: installed first, then the checkout."""
    dirs = [prefix / "share" / MSG_PACKAGE / "msg" for prefix in _prefixes()]
    root = repo_root()
    if root is not None:
        dirs.append(root / "msg_defs" / "msg")
    return [d for d in dirs if d.is_dir()]
