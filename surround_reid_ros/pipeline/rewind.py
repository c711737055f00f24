"""Telling a source that started over from a late message, for nodes that keep state along stamps.

A bag played again, or looped (``play --loop``), sends stamps that go back to its start; so does
a recording restarted. A node that keeps tracks along the stamps would take every message of
the new pass for a late one of the old and drop it for good. The rule here: a stream whose stamp
goes back by more than ``threshold_ns`` from the newest it sent has rewound; its messages are
held for the new timeline; once every stream that still sends has rewound, the node starts over
and takes the held messages. A single stray stamp is no rewind: a rewind that one stream alone
carries (the others silent) needs a second message that goes on from the first; and when the
stream's next message is back on the current timeline, or none follows it for ``silent_s``,
what was held for it is late after all. Two streams that go back together are a rewind at once,
even where they are the two halves of one frame (an image and its detections), which one stray
frame sent again would also carry back: a player in lockstep sends a frame and waits for its
answer, so waiting for the next frame to confirm would stall it at every new pass.

Each stream's messages come in order from one publisher (DDS keeps a writer's order), so once a
stream has rewound no message of its old pass follows; the old pass's last messages of the
streams that have not rewound yet are still taken on the old timeline.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Hashable, Iterable, Sequence
from typing import Any

from surround_reid_ros.pipeline.stamp_sync import ExactStampSync


class Verdict(enum.Enum):
    CURRENT = "current"  # on the current timeline: use it
    HOLD = "hold"  # its stream has rewound, the others not yet: keep it for the new timeline
    RESTART = "restart"  # the last stream has rewound: start over, then take what was held and this
    STRAY = "stray"  # the stream is back on the current timeline: what was held for it is late; use this


class RewindDetector:
    """Per stream: the newest stamp of the current timeline, and whether it has rewound."""

    CONFIRM = 2  # messages on the new timeline that make a rewind of one stream alone (one could be a stray)

    def __init__(self, streams: Iterable[Hashable], threshold_ns: int, silent_s: float) -> None:
        if threshold_ns <= 0:
            raise ValueError("threshold_ns must be > 0")
        self.streams = tuple(streams)
        self.threshold_ns = int(threshold_ns)
        self.silent_s = float(silent_s)
        self._newest: dict[Hashable, int] = {}  # current timeline
        self._rewound: dict[Hashable, int] = {}  # stream -> newest stamp of its new timeline
        self._count: dict[Hashable, int] = {}  # stream -> its messages on the new timeline
        self._arrival: dict[Hashable, float] = {}
        self.restarts = 0
        self.last_jump_ns = 0  # how far the stamps went back at the last restart (the largest stream's)
        self._jump_ns: dict[Hashable, int] = {}

    @property
    def rewound(self) -> list[Hashable]:
        return [s for s in self.streams if s in self._rewound]

    def classify(self, stream: Hashable, stamp_ns: int, now: float) -> Verdict:
        """What to do with ``stream``'s message stamped ``stamp_ns``, arrived at ``now`` (seconds)."""
        self._arrival[stream] = now
        newest = self._newest.get(stream)
        back = newest is not None and stamp_ns < newest - self.threshold_ns
        if stream in self._rewound:
            if not back:  # back on the current timeline: the rewind was one stray stamp
                del self._rewound[stream], self._count[stream], self._jump_ns[stream]
                self._newest[stream] = max(newest, stamp_ns)
                return Verdict.STRAY
            self._rewound[stream] = max(self._rewound[stream], stamp_ns)
            self._count[stream] += 1
        elif not back:
            self._newest[stream] = stamp_ns if newest is None else max(newest, stamp_ns)
            return Verdict.CURRENT
        else:
            self._rewound[stream], self._count[stream] = stamp_ns, 1
            self._jump_ns[stream] = newest - stamp_ns
        if self._complete(now):
            self._restart()
            return Verdict.RESTART
        return Verdict.HOLD

    def due(self, now: float) -> bool:
        """Whether the streams that have rewound are all that still send (the others went silent):
        then the node starts over now (this call counts the restart)."""
        if self._rewound and self._complete(now):
            self._restart()
            return True
        return False

    def expire(self, now: float) -> list[Hashable]:
        """The streams whose one message on a new timeline was followed by nothing for ``silent_s``:
        a stray stamp at the end of what they sent; what was held for them is late."""
        gone = [s for s, n in self._count.items() if n < self.CONFIRM and now - self._arrival[s] > self.silent_s]
        for s in gone:
            del self._rewound[s], self._count[s], self._jump_ns[s]
        return gone

    def settle(self) -> bool:
        """The source has stopped, so the streams that have not rewound will send no more: as
        ``due`` once they fall silent, start over now when what has rewound is a rewind (two
        streams, or one whose next message agreed; this call counts the restart); a lone stray
        stamp is not one, and is forgotten (what was held for it is late)."""
        if not self._rewound:
            return False
        if len(self._rewound) >= 2 or all(n >= self.CONFIRM for n in self._count.values()):
            self._restart()
            return True
        self._rewound.clear()
        self._count.clear()
        self._jump_ns.clear()
        return False

    def _complete(self, now: float) -> bool:
        for s in self.streams:
            arrived = self._arrival.get(s)
            if s not in self._rewound and arrived is not None and now - arrived <= self.silent_s:
                return False  # still sending on the current timeline
        # two streams that went back together are a rewind; one alone, once its next message agrees
        return len(self._rewound) >= 2 or all(n >= self.CONFIRM for n in self._count.values())

    def _restart(self) -> None:
        # the new timeline's newest stamps; streams that had not rewound (silent) start unknown
        self._newest = dict(self._rewound)
        self.last_jump_ns = max(self._jump_ns.values(), default=0)
        self._rewound.clear()
        self._count.clear()
        self._jump_ns.clear()
        self.restarts += 1


class RewindingSync:
    """An ``ExactStampSync`` over a source that may start over: messages of a stream that has
    rewound wait (at most ``queue_size`` per stream, the oldest counted late) until every stream
    has, then the sync starts the new timeline with them."""

    def __init__(self, keys: Sequence[Hashable], queue_size: int, threshold_ns: int, silent_s: float) -> None:
        self.sync = ExactStampSync(keys, queue_size)
        self.detector = RewindDetector(keys, threshold_ns, silent_s) if threshold_ns > 0 else None
        self.queue_size = queue_size
        self._held: dict[Hashable, deque[tuple[int, Any]]] = {k: deque() for k in keys}

    @property
    def restarts(self) -> int:
        return self.detector.restarts if self.detector is not None else 0

    def add(self, key: Hashable, stamp_ns: int, msg: Any, now: float) -> tuple[bool, list[tuple[int, dict]]]:
        """Add one message: whether the timeline started over with it (then the sets returned
        are the new timeline's, and the caller restarts its own state before it uses them), and
        the sets completed, as ``ExactStampSync.add``."""
        verdict = self.detector.classify(key, stamp_ns, now) if self.detector is not None else Verdict.CURRENT
        if verdict is Verdict.STRAY:
            self.sync.late += len(self._held[key])
            self._held[key].clear()
        if verdict in (Verdict.CURRENT, Verdict.STRAY):
            return False, self.sync.add(key, stamp_ns, msg)
        held = self._held[key]
        held.append((stamp_ns, msg))
        if len(held) > self.queue_size:
            held.popleft()
            self.sync.late += 1
        return (True, self._restart()) if verdict is Verdict.RESTART else (False, [])

    def due(self, now: float) -> tuple[bool, list[tuple[int, dict]]]:
        """Call now and then: whether the timeline started over because the streams that have
        not rewound went silent, and the new timeline's sets then; a stray stamp that nothing
        followed is counted late."""
        if self.detector is None:
            return False, []
        for key in self.detector.expire(now):
            self.sync.late += len(self._held[key])
            self._held[key].clear()
        if self.detector.due(now):
            return True, self._restart()
        return False, []

    def _restart(self) -> list[tuple[int, dict]]:
        self.sync.restart()
        arrived = sorted(((stamp, k, msg) for k, held in self._held.items() for stamp, msg in held),
                         key=lambda item: item[0])
        for held in self._held.values():
            held.clear()
        sets = []
        for stamp, key, msg in arrived:
            sets += self.sync.add(key, stamp, msg)
        return sets


class PassSplitter:
    """Offline, for a recording: the pass of the played bag each message of a stream belongs to.

    A replay that looped (``play --loop``) was recorded once per pass, each pass under its own ids;
    scoring a frame from whichever pass's message came first mixes them. A stream's pass goes up
    where its stamps go back, below the newest confirmed stamp of the pass, by more than
    ``threshold_ns`` and by more than half the pass's span so far (a loop goes back to the bag's
    start; a few late messages go back a little), and the next message stays back too. A stamp
    is confirmed once the next one does not go back from it, so one stray stamp far ahead is no
    reference and one stray late stamp is no new pass. Each message that goes back is held until
    its successor says which: :meth:`feed` returns the messages it has decided, as (pass, item),
    and :meth:`flush` the rest at the end.
    """

    def __init__(self, threshold_ns: int) -> None:
        if threshold_ns <= 0:
            raise ValueError("threshold_ns must be > 0")
        self.threshold_ns = int(threshold_ns)
        self._pass: dict[Hashable, int] = {}
        self._first: dict[Hashable, int] = {}  # the pass's first stamp
        self._confirmed: dict[Hashable, int] = {}  # the newest stamp that a successor did not go back from
        self._last: dict[Hashable, int] = {}  # the last stamp taken, not confirmed yet
        self._held: dict[Hashable, tuple[int, Any]] = {}  # a message that went back: (its stamp, item)
        self.passes = 1  # the most passes of any stream

    def _back(self, stream: Hashable, stamp_ns: int) -> bool:
        ref = self._confirmed.get(stream, self._last.get(stream))
        if ref is None:
            return False
        span = ref - self._first.get(stream, ref)
        return stamp_ns < ref - max(self.threshold_ns, span // 2)

    def _take(self, stream: Hashable, stamp_ns: int) -> None:
        last = self._last.get(stream)
        if last is not None and stamp_ns >= last - self.threshold_ns:  # the last one is not a stray ahead
            self._confirmed[stream] = max(self._confirmed.get(stream, last), last)
        self._last[stream] = stamp_ns
        self._first.setdefault(stream, stamp_ns)

    def feed(self, stream: Hashable, stamp_ns: int, item: Any) -> list[tuple[int, Any]]:
        out: list[tuple[int, Any]] = []
        pass_ = self._pass.get(stream, 0)
        back = self._back(stream, stamp_ns)
        if stream in self._held:
            held_stamp, held = self._held.pop(stream)
            if back:  # two in a row: the stream started over at the held message
                pass_ += 1
                self._pass[stream] = pass_
                self.passes = max(self.passes, pass_ + 1)
                for key in (self._confirmed, self._last, self._first):
                    key.pop(stream, None)
                self._take(stream, held_stamp)
                self._take(stream, stamp_ns)
                return [(pass_, held), (pass_, item)]
            out.append((pass_, held))  # a stray: late, of this pass
        elif back:
            self._held[stream] = (stamp_ns, item)
            return out
        self._take(stream, stamp_ns)
        out.append((pass_, item))
        return out

    def flush(self) -> list[tuple[int, Any]]:
        """What is still held (a last message that went back, with none after it), as of its pass."""
        out = [(self._pass.get(stream, 0), item) for stream, (_, item) in self._held.items()]
        self._held.clear()
        return out
