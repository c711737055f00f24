"""Why conflicts were not joined: the track-to-track step's state at each conflict frame.

A conflict (``evaluation.metrics.SwitchEvent``) is one vehicle under two global ids in two cameras
at once, charged every frame until the ids agree; the fusion's track-to-track step
(``core.fusion.reconciliation``) is what joins them. To say what held it back, the tracks, fused
once and scored (which finds the conflict frames), are fused again, identically, and right after
each such frame the engine is asked (``FusionEngine.merge_blocker``) which of its tests the vehicle's
two tracks fail. The counts say which of the step's parameters, or which evidence, to look at.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence

from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.lab.evaluation.metrics import SwitchEvent
from surround_reid_ros.lab.offline import FrameImage, TrackedFrame


def conflict_blockers(frames: Sequence[TrackedFrame], switches: Iterable[SwitchEvent],
                      make_engine: Callable[[], FusionEngine]) -> Counter[str]:
    """Conflict frames of one sequence by what held the track-to-track step back (``MERGE_BLOCKERS``).

    ``switches`` are the global-mode switches of the frames fused by an engine equal to the fresh
    one ``make_engine`` gives (the replay has to repeat that fusion)."""
    at: dict[tuple[str, int], list] = defaultdict(list)
    for event in switches:
        if event.kind == "conflict":
            at[(event.camera, event.stamp_ns)].append(event)
    counts: Counter[str] = Counter()
    if not at:
        return counts
    engine = make_engine()
    for f in frames:
        engine.process(f.camera, f.stamp_ns, f.tracklets, FrameImage(f.camera, f.stamp_ns, f.jpeg))
        for event in at.get((f.camera, f.stamp_ns), ()):
            counts[engine.merge_blocker(event.camera, event.pred_id, event.previous_camera, event.previous_pred_id,
                                        f.stamp_ns)] += 1
    return counts
