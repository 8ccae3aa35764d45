"""Joining a node's inputs by stamp, and logging what was rejected: pure Python (no rclpy, no message package).

``StampJoin`` releases one set of records per stamp once every topic of it has arrived; ``RejectionLog`` counts and
logs rejected inputs per kind, throttled per kind; ``InputJoin`` is the input stage of a lockstep node built from
both: read a serialized message with its contract reader, join it, log every kind of rejection. The nodes use
them through rclpy callbacks, the bag tools and the tests without any ROS at all.
"""
from __future__ import annotations

import time
from typing import Callable

__all__ = ['StampJoin', 'RejectionLog', 'InputJoin', 'JOIN_WHY']


class StampJoin:
    """Collects messages of several topics and releases them as one set per stamp, in stamp order.

    Lockstep nodes need "all inputs of step k" before they act; messages of one step can arrive in any order
    and interleave with the next step's, so they are keyed by their integer-nanosecond stamp. ``add`` returns
    the completed set (a dict topic -> record) when the last missing topic of that stamp arrives, else None.
    A second record of a topic for a stamp still pending replaces the first (counted in ``duplicates``).

    Memory stays bounded whatever the publishers send (issue 9, hostile publishers); every record or set that is
    not released is counted in ``dropped`` and, by reason, in ``dropped_by_reason``:

    - ``late``: a record for a stamp <= the last released one (a duplicate of an answered step, a stamp from the
      past); sets are released in stamp order only.
    - ``incomplete``: pending sets older than a set that completes (a lost message: that step can never
      complete), and pending sets more than ``max_ahead_ns`` after it (see ``ahead``).
    - ``ahead``: a record stamped more than ``max_ahead_ns`` after the last released stamp (a far-future stamp,
      e.g. 1e18 ns or a wall-clock stamp on a sim-time graph). Released, it would make every later in-time set
      ``late``. Default 10 s: a lockstep plant is one step (0.02 s) ahead of the last released set, a realtime
      one a few steps; 10 s also covers one input topic lagging the others by seconds (a starved recorder's bag),
      and bounds what one bad-but-complete set can cost: 10 s of dropped inputs. Before the first release there
      is no reference time, so the first complete set is taken as it is. ``max_ahead_ns=None``: no window (an
      offline reader of a trusted recording may prefer that to dropping data after a jump in time).
    - ``overflow``: more than ``max_pending`` incomplete sets: the OLDEST is dropped. Default 1000 sets (20 s of
      50 Hz steps; 0.5 MB measured with tracemalloc for three of four records each): a lockstep node never has
      more than two incomplete sets, so only a flood of distinct stamps inside the ``ahead`` window reaches it.
      Why the oldest: newer data is the one still completing, and dropping the newest instead would let a flood
      of never-completing stamps below the next real step block every later set for good.

    ``pending`` is the current number of incomplete sets, ``pending_high`` the most there ever were.
    """

    __slots__ = ('topics', '_pending', 'last_released', 'dropped', 'dropped_by_reason', 'duplicates',
                 'max_pending', 'max_ahead_ns', '_limit', 'pending_high', '_reported')

    #: defaults of the bounds (see the class docstring for why these values)
    MAX_PENDING = 1000
    MAX_AHEAD_NS = 10_000_000_000
    REASONS = ('late', 'incomplete', 'ahead', 'overflow')

    def __init__(self, topics, max_pending: int = MAX_PENDING, max_ahead_ns: int | None = MAX_AHEAD_NS):
        self.topics = tuple(topics)
        if int(max_pending) < 1 or (max_ahead_ns is not None and int(max_ahead_ns) < 0):
            raise ValueError(f'StampJoin: max_pending {max_pending!r} must be >= 1 and max_ahead_ns '
                             f'{max_ahead_ns!r} >= 0 (or None: no window)')
        self.max_pending = int(max_pending)
        self.max_ahead_ns = None if max_ahead_ns is None else int(max_ahead_ns)
        self._pending: dict[int, dict] = {}
        self.last_released = -1
        self._limit = None                 # newest stamp accepted: last_released + max_ahead_ns (None: no release yet)
        self.dropped = 0
        self.dropped_by_reason = dict.fromkeys(self.REASONS, 0)
        self.duplicates = 0
        self.pending_high = 0
        self._reported: dict = {}

    @property
    def pending(self) -> int:
        return len(self._pending)

    def new_rejections(self) -> dict:
        """{reason: count} of the drops (and 'duplicate' replacements) since the previous call, for a node's log."""
        now = dict(self.dropped_by_reason, duplicate=self.duplicates)
        seen = self._reported
        self._reported = now
        return {k: n - seen.get(k, 0) for k, n in now.items() if n != seen.get(k, 0)}

    def _drop(self, reason: str, n: int = 1):
        self.dropped += n
        self.dropped_by_reason[reason] += n

    def add(self, topic: str, stamp: int, record):
        if stamp <= self.last_released:
            self._drop('late')
            return None
        if self._limit is not None and stamp > self._limit:
            self._drop('ahead')
            return None
        pending = self._pending
        slot = pending.get(stamp)
        if slot is None:
            slot = pending[stamp] = {}
            if len(pending) > self.max_pending:
                oldest = min(pending)
                del pending[oldest]
                self._drop('overflow')
                if oldest == stamp:
                    return None
            if len(pending) > self.pending_high:
                self.pending_high = len(pending)
        elif topic in slot:
            self.duplicates += 1
        slot[topic] = record
        if len(slot) < len(self.topics):
            return None
        del pending[stamp]
        self.last_released = stamp
        if self.max_ahead_ns is not None:
            self._limit = stamp + self.max_ahead_ns
        if pending:
            old = [s for s in pending if s < stamp]
            for s in old:
                del pending[s]
            limit = self._limit
            far = [s for s in pending if s > limit] if limit is not None else []
            for s in far:
                del pending[s]
            if old or far:
                self._drop('incomplete', len(old) + len(far))
        return slot


class RejectionLog:
    """Counts rejected inputs per kind and logs them, throttled PER KIND: the first rejection of a kind is logged
    at once, later ones at most once per ``throttle_s`` of wall time, with the count so far. (rclpy's
    ``throttle_duration_sec`` throttles per call site: a second kind of bad input reaching the same call site
    within the interval would never be logged.) Kinds are a small fixed set chosen by the caller (field or
    reason names), so the dictionaries stay small. ``counts[kind]``: rejections, ``logged[kind]``: lines logged.
    """

    __slots__ = ('_warn', 'throttle_s', '_clock', 'counts', 'logged', '_last')

    def __init__(self, warn: Callable[[str], object], throttle_s: float = 5.0, clock: Callable[[], float] = None):
        self._warn = warn
        self.throttle_s = float(throttle_s)
        self._clock = clock if clock is not None else time.monotonic
        self.counts: dict[str, int] = {}
        self.logged: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def __call__(self, kind: str, detail: str, n: int = 1) -> bool:
        """Count ``n`` rejections of ``kind``; log ``detail`` if the kind's throttle allows. True if logged."""
        c = self.counts[kind] = self.counts.get(kind, 0) + n
        now = self._clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.throttle_s:
            return False
        self._last[kind] = now
        self.logged[kind] = self.logged.get(kind, 0) + 1
        self._warn(f'rejected {kind}: {detail} ({c} so far; logged at most every {self.throttle_s:g} s)')
        return True

    @property
    def total(self) -> int:
        return sum(self.counts.values())


#: what a StampJoin drop reason means, for the log; ``{what}`` names a joined set (a controller's step, a
#: recogniser's sample); ``{ahead_s}`` and ``{pending}`` are the join's bounds
JOIN_WHY = {
    'late': 'stamped at or before the last joined {what} (a repeated or past stamp)',
    'incomplete': 'incomplete {what} set(s) given up (older than a joined {what}, or too far after it)',
    'ahead': 'stamped more than {ahead_s:g} s after the last joined {what}',
    'overflow': 'more than {pending} incomplete {what} sets: the oldest dropped',
    'duplicate': 'a second message of a topic for a stamp still pending (it replaces the first)',
}

#: what a contract reader raises for a message that breaks the contract's layout (ContractError is a ValueError)
READ_ERRORS = (ValueError, OverflowError, TypeError)


class InputJoin:
    """The input stage of a node that acts on complete sets of its inputs: ``add(topic, raw)`` reads the serialized
    message with ``readers[topic]`` (a ``hev_msgs_py.cdr`` reader), joins the record by stamp (``StampJoin``) and
    returns the completed set {topic: record}, else None.

    Every rejection is counted and logged through ``rejections`` (a RejectionLog), each kind throttled on its own:
    ``malformed <topic>`` (the message breaks the contract's layout; counted in ``malformed``) and
    ``<reason> stamp`` for each StampJoin drop reason (see ``JOIN_WHY``). ``what`` names a joined set in the log
    ('step', 'sample'); further keyword arguments go to StampJoin (its bounds).
    """

    __slots__ = ('readers', 'join', 'rejections', 'what', 'malformed', '_why', '_seen')

    def __init__(self, readers: dict, rejections: 'RejectionLog', what: str = 'step', **join_kwargs):
        self.readers = dict(readers)
        self.join = StampJoin(self.readers, **join_kwargs)
        self.rejections = rejections
        self.what = what
        self.malformed = 0
        j = self.join
        ahead_s = (j.max_ahead_ns if j.max_ahead_ns is not None else 0) / 1e9
        self._why = {k: v.format(what=what, ahead_s=ahead_s, pending=j.max_pending) for k, v in JOIN_WHY.items()}
        self._seen = 0                        # dropped + duplicates already logged

    def add(self, topic: str, raw):
        try:
            rec = self.readers[topic](raw)
        except READ_ERRORS as exc:
            self.malformed += 1
            self.rejections(f'malformed {topic}', str(exc))
            return None
        join = self.join
        done = join.add(topic, rec.stamp_ns, rec)
        if join.dropped + join.duplicates != self._seen:
            for reason, n in join.new_rejections().items():
                self.rejections(f'{reason} stamp', f'{self._why[reason]}; last on {topic} stamped {rec.stamp_ns} ns, '
                                f'last joined {self.what} {join.last_released} ns', n)
            self._seen = join.dropped + join.duplicates
        return done

    @property
    def last_released(self) -> int:
        """Stamp of the newest joined set [ns] (-1 before the first)."""
        return self.join.last_released
