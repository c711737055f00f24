"""YAML files the user writes (params files, rig files): read with an error that names the file
and the line, never a parser traceback."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml


class Pairs(list):
    """A YAML mapping as its (key, value) pairs in file order, duplicate keys kept: what a reader
    that applies every section of a params file, as rcl does, needs (a dict keeps the last)."""


class _PairsLoader(yaml.SafeLoader):
    pass


def _construct_pairs(loader: yaml.SafeLoader, node: yaml.MappingNode) -> Pairs:
    loader.flatten_mapping(node)  # YAML merge keys ('<<') as the safe loader takes them
    return Pairs((loader.construct_object(k, deep=True), loader.construct_object(v, deep=True)) for k, v in node.value)


_PairsLoader.add_constructor("tag:yaml.org,2002:map", _construct_pairs)
# Numbers typed as rcl types a params file's plain scalars (strtol, strtod), not as YAML 1.1 does:
# '1e3' is a double (YAML 1.1: a string), '1_000' a string (YAML 1.1: an int)
_INT, _FLOAT = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_PairsLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_PairsLoader.add_implicit_resolver(_INT, re.compile(r"^[-+]?(?:0|[1-9][0-9]*|0[0-7]+|0[xX][0-9a-fA-F]+)$"),
                                   list("-+0123456789"))
_PairsLoader.add_implicit_resolver(
    _FLOAT, re.compile(r"^(?:[-+]?(?:(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|[0-9]+[eE][-+]?[0-9]+"
                       r"|\.(?:inf|Inf|INF))|\.(?:nan|NaN|NAN))$"), list("-+0123456789."))


def read_yaml(path: str | Path, what: str, error: type[Exception] = ValueError, pairs: bool = False) -> Any:
    """The document in ``path`` (with ``pairs``, every mapping as :class:`Pairs`); ``error`` ("{what}
    {path} is not valid YAML at line N: ...") for a file that is not text or not YAML."""
    path = Path(path)
    try:
        return yaml.load(path.read_text(), Loader=_PairsLoader) if pairs else yaml.safe_load(path.read_text())
    except UnicodeDecodeError:
        raise error(f"{what} {path} is not a text file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{what} {path} is not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
