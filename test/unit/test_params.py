"""core.params: a parameter declared once, in its dataclass, read everywhere from there."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from surround_reid_ros.core.params import ParamSpec, from_values, nested, param, specs_of
from surround_reid_ros.pipeline.config import FusionConfig, TrackerConfig


@dataclass(frozen=True)
class Inner:
    lr: float = param(0.5, "learning rate", min=0.0, max=1.0)
    size: int = param(3, "side", unit="px", min=1)
    not_a_parameter: int = 7


@dataclass(frozen=True)
class Outer:
    name: str = param("a", "which", choices=("a", "b"))
    names: tuple[str, ...] = param(("x", "y"), "several")
    inner: Inner = nested(Inner, rename={"lr": "inner_lr"}, only=("lr",))


def test_specs_come_from_the_fields_nested_ones_renamed_and_selected() -> None:
    specs = {s.name: s for s in specs_of(Outer)}
    assert list(specs) == ["name", "names", "inner_lr"]
    assert specs["inner_lr"] == ParamSpec("inner_lr", 0.5, "learning rate", min=0.0, max=1.0)
    assert specs["names"].type_name == "string array" and specs["names"].default == ["x", "y"]
    assert specs_of(Inner)[1].unit == "px"


def test_values_make_the_dataclass_typed_and_checked() -> None:
    made = from_values(Outer, {"name": "b", "names": ["z"], "inner_lr": 1, "unrelated": 3})
    assert made == Outer("b", ("z",), Inner(lr=1.0))
    assert isinstance(made.inner.lr, float)
    assert from_values(Outer, {}) == Outer()
    for values, reason in (({"name": "c"}, "'c' is not one of a, b"), ({"inner_lr": 2.0}, "must be <= 1"),
                           ({"inner_lr": "fast"}, "expected double"), ({"names": "x"}, "expected string array"),
                           ({"inner_lr": float("nan")}, "must be finite"), ({"inner_lr": True}, "expected double")):
        with pytest.raises(ValueError, match=reason):
            from_values(Outer, values, where="/n: ")


def test_check_keeps_integers_integers_and_bools_apart() -> None:
    count = ParamSpec("n", 2, "count", min=1)
    assert count.check(3) is None and "expected integer" in count.check(3.0) and "expected integer" in count.check(True)
    assert "must be >= 1" in count.check(0)
    assert ParamSpec("on", True, "switch").check(1) is not None


def test_the_node_configs_declare_every_tracking_and_fusion_parameter() -> None:
    """What the algorithms' dataclasses take is what the nodes declare (the SiamRPN++ step's lr as
    scale_lr), each with a description; defaults as the dataclasses'."""
    tracker = {s.name: s for s in TrackerConfig.parameters()}
    assert {"camera", "weights", "device", "threads", "scale_lr", "penalty_k", "t1", "n_occluded",
            "wheel_gate_chi2"} <= set(tracker) and "lr" not in tracker and "exemplar_size" not in tracker
    fusion = {s.name: s for s in FusionConfig.parameters()}
    assert {"cameras", "rig_file", "threshold", "merge_frames", "ground_sigma_m", "first_global_id"} <= set(fusion)
    assert all(s.description for s in (*tracker.values(), *fusion.values()))
    assert TrackerConfig.from_values({"scale_lr": 0.2, "t1": 0.5}).step.lr == 0.2
    assert FusionConfig.from_values({"cameras": ["front", "left"]}).cameras == ("front", "left")
    assert FusionConfig.from_values({}) == FusionConfig()
