"""io.rewind.RewindDetector: a source that started over (a bag looped) against a late or stray stamp."""

from __future__ import annotations

import pytest

from surround_reid_ros.pipeline.rewind import RewindDetector, Verdict

S = 1_000_000_000
FRAME = S // 30


def _pass(detector: RewindDetector, streams: list[str], frames: range, t0: float = 0.0) -> list[Verdict]:
    return [detector.classify(s, k * FRAME, t0 + k / 30) for k in frames for s in streams]


def test_a_loop_restarts_once_every_stream_has_gone_back() -> None:
    detector = RewindDetector(["image", "detections"], threshold_ns=S, silent_s=2.0)
    assert set(_pass(detector, ["image", "detections"], range(90))) == {Verdict.CURRENT}
    # the loop: images come back first, the last detections of the old pass straggle after them
    assert detector.classify("image", 0, 3.0) is Verdict.HOLD
    assert detector.classify("detections", 89 * FRAME + 1, 3.0) is Verdict.CURRENT  # still the old pass
    assert detector.classify("image", FRAME, 3.01) is Verdict.HOLD
    assert detector.restarts == 0 and detector.rewound == ["image"]
    assert detector.classify("detections", 0, 3.02) is Verdict.RESTART
    assert detector.restarts == 1 and detector.rewound == [] and detector.last_jump_ns == 89 * FRAME + 1
    assert detector.classify("detections", FRAME, 3.03) is Verdict.CURRENT
    # the new pass is the current timeline now; a second loop restarts again
    assert set(_pass(detector, ["image", "detections"], range(2, 90), 3.1)) == {Verdict.CURRENT}
    verdicts = _pass(detector, ["image", "detections"], range(2), 7.0)
    assert verdicts == [Verdict.HOLD, Verdict.RESTART, Verdict.CURRENT, Verdict.CURRENT] and detector.restarts == 2


def test_a_stray_or_a_little_late_stamp_is_no_rewind() -> None:
    detector = RewindDetector(["image", "detections"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["image", "detections"], range(90))
    assert detector.classify("image", 80 * FRAME, 3.0) is Verdict.CURRENT  # 0.3 s late: the node's own late rule
    assert detector.classify("image", 0, 3.0) is Verdict.HOLD  # a stamp of 0 among the others
    assert detector.classify("image", 90 * FRAME, 3.03) is Verdict.STRAY  # back on the timeline: drop what was held
    assert detector.classify("detections", 90 * FRAME, 3.03) is Verdict.CURRENT
    assert detector.restarts == 0 and detector.rewound == []
    # a stream alone (the others silent) needs two messages on its new timeline
    alone = RewindDetector(["tracklets"], threshold_ns=S, silent_s=2.0)
    _pass(alone, ["tracklets"], range(90))
    assert alone.classify("tracklets", 0, 3.0) is Verdict.HOLD
    assert alone.classify("tracklets", 91 * FRAME, 3.03) is Verdict.STRAY
    assert alone.classify("tracklets", 0, 3.06) is Verdict.HOLD
    assert alone.classify("tracklets", FRAME, 3.1) is Verdict.RESTART


def test_a_silent_stream_does_not_hold_the_others_back() -> None:
    detector = RewindDetector(["left", "front", "right"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["left", "front", "right"], range(60))  # until t = 2 s
    _pass(detector, ["left", "front"], range(60, 90))  # the right camera stops at 2 s
    verdicts = [detector.classify(c, k * FRAME, 4.0 + k / 30) for k in range(2) for c in ("left", "front")]
    assert verdicts == [Verdict.HOLD, Verdict.RESTART, Verdict.CURRENT, Verdict.CURRENT]  # right silent by then
    # the right camera, back on the new timeline later, is taken as it is
    assert detector.classify("right", 5 * FRAME, 4.2) is Verdict.CURRENT
    # with the third camera still sending, the rewound ones wait for it, or for its silence
    detector = RewindDetector(["left", "front", "right"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["left", "front", "right"], range(90))
    assert [detector.classify(c, k * FRAME, 3.0) for k in range(2) for c in ("left", "front")] == [Verdict.HOLD] * 4
    assert not detector.due(4.0) and detector.due(5.1) and detector.restarts == 1


def test_threshold_must_be_positive() -> None:
    with pytest.raises(ValueError):
        RewindDetector(["a"], threshold_ns=0, silent_s=1.0)


def test_a_stray_stamp_that_nothing_follows_expires() -> None:
    detector = RewindDetector(["left", "front"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["left", "front"], range(60))
    assert detector.classify("left", 0, 2.0) is Verdict.HOLD  # the last message of a replay, stamped first
    assert detector.expire(3.0) == [] and detector.expire(4.1) == ["left"] and detector.rewound == []
    assert not detector.due(10.0) and detector.restarts == 0


def test_a_source_that_stopped_settles_a_rewind_or_a_stray() -> None:
    # the left camera went back and its next frame agrees; the front, still sending, then stops
    detector = RewindDetector(["left", "front"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["left", "front"], range(60))
    assert [detector.classify("left", k * FRAME, 2.0) for k in range(2)] == [Verdict.HOLD] * 2
    assert detector.settle() and detector.restarts == 1 and detector.rewound == []
    assert detector.classify("left", 2 * FRAME, 2.1) is Verdict.CURRENT  # the new pass is current
    # one stamp back alone is a stray: settling forgets it and does not start over
    detector = RewindDetector(["left", "front"], threshold_ns=S, silent_s=2.0)
    _pass(detector, ["left", "front"], range(60))
    assert detector.classify("left", 0, 2.0) is Verdict.HOLD
    assert not detector.settle() and detector.restarts == 0 and detector.rewound == []
    assert detector.classify("left", 60 * FRAME, 2.1) is Verdict.CURRENT
    assert not detector.settle()  # nothing held


def test_rewinding_sync_pairs_both_passes_of_a_looped_bag() -> None:
    from surround_reid_ros.pipeline.rewind import RewindingSync

    sync = RewindingSync(("image", "detections"), queue_size=10, threshold_ns=S, silent_s=2.0)
    emitted, restarts_at = [], []
    for lap in range(2):
        for k in range(60):
            for key in ("image", "detections"):
                restarted, sets = sync.add(key, k * FRAME, (lap, key, k), 3.0 * lap + k / 30)
                if restarted:
                    restarts_at.append((lap, k))
                emitted += [(s, m["image"][0]) for s, m in sets]
    # the second lap starts over once both inputs have gone back; nothing of it is lost
    assert restarts_at == [(1, 0)] and sync.restarts == 1
    assert emitted == [(k * FRAME, lap) for lap in range(2) for k in range(60)]
    assert sync.sync.late == 0 and sync.sync.unmatched == 0
    # off: the second lap is late, as a plain ExactStampSync has it
    off = RewindingSync(("image", "detections"), queue_size=10, threshold_ns=0, silent_s=2.0)
    for _lap in range(2):
        for k in range(60):
            for key in ("image", "detections"):
                off.add(key, k * FRAME, None, 0.0)
    assert off.sync.matched == 60 and off.sync.late == 120 and off.restarts == 0
