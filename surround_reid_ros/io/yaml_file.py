"""YAML files the user writes (params files, rig files): read with an error that names the file
and the line, never a parser traceback."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def read_yaml(path: str | Path, what: str, error: type[Exception] = ValueError) -> Any:
    """The document in ``path``; ``error`` ("{what} {path} is not valid YAML at line N: ...") for a
    file that is not text or not YAML."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except UnicodeDecodeError:
        raise error(f"{what} {path} is not a text file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{what} {path} is not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
