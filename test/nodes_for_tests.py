"""A node type used only by the launcher tests: it fails on purpose after a moment."""

from __future__ import annotations

from typing import Any

from surround_reid_ros.core.params import ParamSpec
from surround_reid_ros.ros.nodes.base import SurroundNode


class FailingNode(SurroundNode):
    PARAMETERS = (ParamSpec("fail_after", 0.5, "seconds before the deliberate failure", min=0.0),)

    def __init__(self, node_name: str = "failing", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._timer = self.create_timer(float(self.params["fail_after"]), self._guard(self._fail))

    def _fail(self) -> None:
        raise RuntimeError("deliberate failure for the launcher test")
