"""A graph's params file as rcl reads it, and the node graph it names.

A params file is an ordinary ROS 2 parameter file. Besides each node's own
``/<namespace>/<name>: ros__parameters:`` section it has one for the launcher::

    surround_reid_launch:
      ros__parameters:
        namespace: /surround_reid
        nodes: [sensor_monitor]          # node names, started in this order
        sensor_monitor:
          type: sensor_monitor           # registry name or module:Class

``surround-reid launch``, ``launch/surround_reid.launch.py`` and the offline runs (which take the
nodes' sections as the nodes do) all read it here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from surround_reid_ros.core.errors import ParameterError
from surround_reid_ros.core.yaml_file import Pairs, read_yaml

LAUNCH_SECTION = "surround_reid_launch"


NODE_NAME_TOKEN = re.compile(r"[A-Za-z_*][A-Za-z0-9_*]*")  # a node or namespace name as rcl takes it, or a wildcard


@dataclass(frozen=True)
class NodeEntry:
    name: str
    type: str
    namespace: str

    @property
    def fqn(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"


@dataclass(frozen=True)
class GraphSpec:
    params_file: Path
    nodes: tuple[NodeEntry, ...]


def section_applies(key: str, fqn: str) -> bool:
    """Whether the params file section ``key`` sets the parameters of the node ``fqn``, as rcl
    reads a params file: a key is a fully qualified node name ('/' put in front of a relative
    one), '*' matches one name token or part of one, '**' any number of tokens."""
    tokens = (key if key.startswith("/") else "/" + key).strip("/").split("/")
    pattern = ""
    for token in tokens:
        if token == "**":
            pattern += "(?:/[^/]+)*"
        else:
            pattern += "/" + "[^/]*".join(re.escape(part) for part in token.split("*"))
    return re.fullmatch(pattern, fqn) is not None


@dataclass(frozen=True)
class ParamsFile:
    """A params file as rcl reads it: its sections in file order, each a node name (nested
    namespaces joined, '/' in front) and its ``ros__parameters`` as written (nested mappings kept).
    A node name may have several sections (rcl applies every one; a YAML dict keeps the last)."""

    path: Path
    sections: tuple[tuple[str, dict], ...]

    def node_parameters(self, fqn: str) -> dict:
        """The parameters the node ``fqn`` is given, by their dotted names ('a: {b: 1}' is 'a.b'), as
        rcl applies a file: the sections of one name merged in file order into the place of its first,
        then every name that applies in the order of first appearance, a later one overriding an
        earlier ('/**', '/ns/node', '/**' again: the node's own value wins)."""
        by_name: dict[str, dict] = {}
        for key, params in self.sections:
            by_name.setdefault(key, {}).update(_dotted(params))
        merged: dict = {}
        for key, params in by_name.items():
            if section_applies(key, fqn):
                merged.update(params)
        return merged

    def section(self, name: str) -> dict:
        """The parameters of the sections named exactly ``name`` (no wildcards), merged in file order,
        nested mappings kept: the launcher's own section."""
        merged: dict = {}
        for key, params in self.sections:
            if key == "/" + name.strip("/"):
                _merge(merged, params)
        return merged


def _dotted(params: dict, prefix: str = "") -> dict:
    out: dict = {}
    for name, value in params.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = value
    return out


def _merge(into: dict, params: dict) -> None:
    for name, value in params.items():
        if isinstance(value, dict) and isinstance(into.get(name), dict):
            _merge(into[name], value)
        else:
            into[name] = value


def _as_dict(pairs: Pairs, where: str) -> dict:
    """A parameters mapping with its duplicate keys merged, the later over the earlier; a value that
    no ROS parameter can hold (a list of mixed types, of lists or of mappings) is a ParameterError,
    as rcl refuses the file."""
    out: dict = {}
    for key, value in pairs:
        if isinstance(value, Pairs):
            value = _as_dict(value, where)
        elif isinstance(value, list):
            kinds = {type(v) for v in value}
            if len(kinds) > 1 or kinds & {list, Pairs, dict, type(None)}:
                raise ParameterError(f"{where}: parameter {key!r} is a list of "
                                     f"{', '.join(sorted(k.__name__ for k in kinds))}: a ROS parameter's list "
                                     "holds one type of scalar")
        _merge(out, {key: value})
    return out


def load_params_yaml(path: str | Path) -> ParamsFile:
    """Read a params file as rcl does: sections of one node name are all applied, and a key that is
    not ``ros__parameters`` is a namespace holding further sections (``ns: {node: {ros__parameters:
    ...}}`` is the node /ns/node). One ParameterError for what rcl would refuse."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"params file {path} " + ("is not a file" if path.exists() else "does not exist"))
    data = read_yaml(path, "params file", ParameterError, pairs=True)
    if not isinstance(data, Pairs):
        raise ParameterError(f"params file {path}: expected a mapping of node names to ros__parameters")
    sections: list[tuple[str, dict]] = []

    def walk(pairs: Pairs, prefix: str, written: str) -> None:  # written: the section's name as the file has it
        keys = [k for k, _ in pairs]
        if "ros__parameters" in keys and len(set(map(str, keys))) > 1:  # rcl: "error creating param namespace"
            raise ParameterError(f"params file {path}: section {written!r} holds other keys beside "
                                 f"'ros__parameters' ({', '.join(str(k) for k in keys if k != 'ros__parameters')})")
        for key, value in pairs:
            if isinstance(key, int | float):  # a node name as the file wrote it, which the token check refuses
                key = str(key)
            if key == "ros__parameters" and prefix:
                if not isinstance(value, Pairs | None):
                    raise ParameterError(f"params file {path}: section {written!r}: 'ros__parameters' "
                                         "must be a mapping of parameter names to values")
                sections.append((prefix, _as_dict(value or Pairs(), f"params file {path}: section {written!r}")))
                continue
            name = f"{written}.{key}" if written else str(key)
            if not (isinstance(key, str) and key.strip("/") and isinstance(value, Pairs) and value):
                raise ParameterError(f"params file {path}: section {name!r} has no 'ros__parameters'")
            bad = [t for t in key.strip("/").split("/") if not NODE_NAME_TOKEN.fullmatch(t)]
            if bad:  # rcl refuses the file: a token that starts with a digit, or holds '-', ' ', ...
                raise ParameterError(f"params file {path}: section {name!r}: {bad[0]!r} is no node or namespace "
                                     "name (letters, digits and '_', not first a digit; '*' and '**' as wildcards)")
            walk(value, f"{prefix}/{key.strip('/')}", name)

    walk(data, "", "")
    return ParamsFile(path=path, sections=tuple(sections))


def load_graph(path: str | Path) -> GraphSpec:
    path = Path(path)
    data = load_params_yaml(path)
    if not any(key == "/" + LAUNCH_SECTION for key, _ in data.sections):
        raise ParameterError(f"params file {path} has no '{LAUNCH_SECTION}' section naming the nodes to start")
    params = data.section(LAUNCH_SECTION)
    namespace = params.get("namespace", "/")
    names = params.get("nodes")
    if not isinstance(namespace, str) or not namespace.startswith("/"):
        raise ParameterError(f"params file {path}: {LAUNCH_SECTION}.namespace must be an absolute namespace string")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ParameterError(f"params file {path}: {LAUNCH_SECTION}.nodes must be a non-empty list of node names")
    entries = []
    for name in names:
        node = params.get(name)
        if not isinstance(node, dict) or not isinstance(node.get("type"), str):
            raise ParameterError(f"params file {path}: {LAUNCH_SECTION}.{name}.type (a string) is missing")
        node_namespace = node.get("namespace", namespace)
        if not isinstance(node_namespace, str) or not node_namespace.startswith("/"):
            raise ParameterError(f"params file {path}: {LAUNCH_SECTION}.{name}.namespace must be an absolute "
                                 "namespace string")
        entries.append(NodeEntry(name=name, type=node["type"], namespace=node_namespace))
    if len({e.fqn for e in entries}) != len(entries):
        raise ParameterError(f"params file {path}: two nodes share one name")
    return GraphSpec(params_file=path.resolve(), nodes=tuple(entries))
