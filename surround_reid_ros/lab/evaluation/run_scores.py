"""`surround-reid eval`: a recorded run (or MOTChallenge files) scored against the ground truth.

What ``score_run_bag`` returns is what the command prints and writes: the results per kind of id
(local: the camera trackers', global: the fusion's), notes about the recording (looped passes,
frames that came twice), the wheel points' errors when asked, and the graph's recorded
/diagnostics (its inputs' last reports and its memory over the run).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.lab.evaluation.diagnostics import StatusSample, read_diagnostics
from surround_reid_ros.lab.evaluation.metrics import EvaluationResult, evaluate

TITLES = {"local": "local ids (camera trackers)", "global": "global ids (fusion)", "mot": "MOTChallenge files"}


@dataclass
class RunScores:
    results: dict[str, EvaluationResult]  # "local", "global" or "mot" -> its scores
    notes: list[str] = field(default_factory=list)  # what the reader should know about the recording
    wheels: dict | None = None  # (camera, visibility) -> wheel point errors, with --wheels
    diagnostics: list[StatusSample] | None = None  # the recorded /diagnostics (bags only)

    def to_dict(self) -> dict:
        numbers: dict = {k: r.to_dict() for k, r in self.results.items()}
        if self.wheels is not None:
            numbers["wheels"] = {f"{cam}/{vis}": e.summary() for (cam, vis), e in self.wheels.items()}
        return numbers


def score_mot_files(gt: Path, pred: Path, iou: float = 0.5, carry: str = "last_frame") -> RunScores:
    """A MOTChallenge result file against its ground truth (local ids of one camera)."""
    from surround_reid_ros.lab.evaluation.mot_files import read_mot_sequence

    try:
        frames = read_mot_sequence(gt, pred)
    except (OSError, ValueError) as exc:
        raise UserError(str(exc)) from None
    return RunScores({"mot": evaluate(frames, mode="local", iou_threshold=iou, carry=carry)})


def score_run_bag(run_bag: Path, gt: Path | None = None, iou: float = 0.5, carry: str = "last_frame",
                  min_visibility: float = 0.0, wheels: bool = False) -> RunScores:
    """The tracklets and global ids a run bag recorded, against the ground truth in it or in ``gt``."""
    from surround_reid_ros.lab.evaluation.from_bags import frames_for, read_bag_outputs

    outputs = read_bag_outputs(run_bag, gt, min_visibility=min_visibility)
    scores = RunScores({}, notes=_recording_notes(outputs))
    try:
        for kind, present in (("local", outputs.local), ("global", outputs.global_)):
            if present:
                scores.results[kind] = evaluate(frames_for(outputs, kind), mode=kind, iou_threshold=iou, carry=carry)
    except ValueError as exc:
        raise UserError(f"{run_bag}: {exc}") from None
    if not scores.results:
        raise UserError(f"bag {run_bag} has no /surround_reid/<camera>/tracklets or /surround_reid/global_ids to "
                        "score")
    if wheels:
        from surround_reid_ros.lab.evaluation.wheels import wheel_errors

        if not outputs.local:
            raise UserError(f"--wheels: bag {run_bag} has no /surround_reid/<camera>/tracklets")
        scores.wheels = wheel_errors(outputs, iou_threshold=iou)
    scores.diagnostics = read_diagnostics(run_bag)
    return scores


def _recording_notes(outputs) -> list[str]:
    notes = []
    if outputs.passes > 1:
        left = ", ".join(f"{n} {kind}" for kind, n in outputs.later_passes.items())
        notes.append(f"the recording holds {outputs.passes} passes of the played bag (a looped replay, each pass "
                     f"under its own ids): scored the first only, leaving out the others' messages ({left})")
    if outputs.repeated:
        again = ", ".join(f"{n} of {kind}" for kind, n in outputs.repeated.items())
        notes.append(f"camera frames that came again within the pass ({again}) are scored from their first message")
    return notes
