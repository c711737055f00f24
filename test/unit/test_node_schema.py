"""The files generated from the parameters' declarations hold: each default params file reads, as rcl
reads it, as every parameter at its default, and passes its node's JSON schema; the graph file's
node sections pass theirs, and the schemas reject what rclpy would."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from surround_reid_ros.core.paths import default_params_file
from surround_reid_ros.pipeline.graph_file import load_graph, load_params_yaml
from surround_reid_ros.ros.nodes import schema
from surround_reid_ros.ros.nodes.registry import NODE_TYPES

ROOT = Path(__file__).resolve().parents[2]


def node_schema(node_type: str) -> dict:
    return json.loads((ROOT / "params" / "schema" / f"{node_type}.schema.json").read_text())


@pytest.mark.parametrize("node_type", sorted(NODE_TYPES))
def test_a_default_file_reads_as_every_parameter_at_its_default(node_type: str) -> None:
    path = ROOT / "params" / "defaults" / f"{node_type}.yaml"
    read = load_params_yaml(path).node_parameters(f"/surround_reid/{node_type}")
    specs = schema.base_parameters() + schema.node_parameters(node_type)
    assert read == {spec.name: spec.default for spec in specs}
    assert all(type(read[spec.name]) is type(spec.default) for spec in specs)  # 1.0 stays a double
    import yaml

    jsonschema.validate(yaml.safe_load(path.read_text()), node_schema(node_type))


def test_the_graph_files_sections_pass_their_nodes_schemas() -> None:
    graph = load_graph(default_params_file())
    data = load_params_yaml(graph.params_file)
    for entry in graph.nodes:
        section = {"/**": {"ros__parameters": data.node_parameters(entry.fqn)}}
        jsonschema.validate(section, node_schema(entry.type))


@pytest.mark.parametrize(("parameters", "why"), [
    ({"penalty_k": "high"}, "is not of type 'number'"),
    ({"threads": 1.5}, "is not of type 'integer'"),
    ({"camera": "rear"}, "is not one of"),
    ({"t1": 1.5}, "is greater than the maximum"),
    ({"penalty_kk": 0.1}, "Additional properties are not allowed"),
])
def test_the_schema_rejects_what_the_node_would(parameters: dict, why: str) -> None:
    with pytest.raises(jsonschema.ValidationError, match=why):
        jsonschema.validate({"/**": {"ros__parameters": parameters}}, node_schema("camera_tracker"))
