"""hev_msgs_py.join: the stamp join, the per-kind throttled rejection log and the input stage built from them, as
plain Python (no rclpy): bounded memory whatever publishers send, every rejection counted and logged."""
import random
import struct

import pytest

from hev_msgs_py import cdr
from hev_msgs_py import cdr_write as W
from hev_msgs_py.data import PedalSample, VehicleMotion
from hev_msgs_py.join import InputJoin, RejectionLog, StampJoin

MS = 1_000_000
DT = 20 * MS                      # the contract's 50 Hz step


def _reference_join(topics, events):
    """The join as it was before issue 9 (unbounded), for the bit-identical check on valid streams."""
    pending, last, out = {}, -1, []
    for topic, stamp, rec in events:
        if stamp <= last:
            continue
        slot = pending.setdefault(stamp, {})
        slot[topic] = rec
        if len(slot) == len(topics):
            del pending[stamp]
            last = stamp
            for s in [s for s in pending if s < stamp]:
                del pending[s]
            out.append((stamp, dict(slot)))
    return out


def test_stamp_join_equals_the_unbounded_join_on_valid_streams():
    topics = ('a', 'b', 'c')
    r = random.Random(4)
    events = []
    for k in range(3000):
        evs = [(t, k * DT, (t, k)) for t in topics if not (k % 97 == 5 and t == 'b')]   # a few lost messages
        r.shuffle(evs)
        events += evs
    # interleave neighbouring steps a little (DDS delivers topics independently)
    for i in range(0, len(events) - 4, 7):
        events[i], events[i + 3] = events[i + 3], events[i]
    j = StampJoin(topics)
    got = [(st, dict(s)) for topic, st, rec in events if (s := j.add(topic, st, rec)) is not None]
    want = _reference_join(topics, events)
    assert got == want and 2000 < len(got) < 3000
    assert j.dropped_by_reason['ahead'] == j.dropped_by_reason['overflow'] == 0
    assert j.pending_high <= 3


def test_stamp_join_bounds_and_counts():
    j = StampJoin(('a', 'b'), max_pending=3, max_ahead_ns=100)
    assert j.add('a', 10**18, 0) is None                     # no reference before the first release: kept
    assert j.add('a', 10, 1) is None and j.add('b', 10, 2) == {'a': 1, 'b': 2}
    assert j.pending == 0                                     # 1e18 dropped (too far after the release)
    assert j.dropped_by_reason == {'late': 0, 'off-grid': 0, 'incomplete': 1, 'ahead': 0, 'overflow': 0}
    assert j.add('a', 10, 3) is None and j.dropped_by_reason['late'] == 1
    assert j.add('a', 111, 4) is None and j.dropped_by_reason['ahead'] == 1
    assert j.add('a', 110, 5) is None and j.pending == 1     # exactly at the window edge: kept
    for st in (11, 12, 13):
        j.add('a', st, st)
    assert j.pending == 3 and j.dropped_by_reason['overflow'] == 1 and 11 not in j._pending   # the oldest went
    assert j.pending_high == 3
    assert j.add('a', 12, 'again') is None and j.duplicates == 1
    assert j.add('b', 13, 'b13') == {'a': 13, 'b': 'b13'}    # 12 (older) dropped, 110 (within 13 + 100) kept
    assert j.dropped_by_reason == {'late': 1, 'off-grid': 0, 'incomplete': 2, 'ahead': 1, 'overflow': 1}
    assert j.dropped == 5 and j.pending == 1
    assert j.new_rejections() == {'late': 1, 'incomplete': 2, 'ahead': 1, 'overflow': 1, 'duplicate': 1}
    assert j.new_rejections() == {}
    j.add('b', 10, 0)
    assert j.new_rejections() == {'late': 1}
    with pytest.raises(ValueError, match='max_pending'):
        StampJoin(('a',), max_pending=0)
    free = StampJoin(('a',), max_ahead_ns=None)               # no window: any later stamp is joined
    assert free.add('a', 1, 1) == {'a': 1} and free.add('a', 10 ** 18, 2) == {'a': 2}


def test_rejection_log_throttles_per_kind():
    now = [0.0]
    lines = []
    log = RejectionLog(lines.append, throttle_s=5.0, clock=lambda: now[0])
    assert log('speed input', 'speed = nan') is True
    assert log('speed input', 'speed = inf') is False         # same kind within 5 s: counted, not logged
    assert log('soc input', 'soc = 1.5', 3) is True           # another kind: logged at once
    now[0] = 4.9
    assert log('speed input', 'x') is False
    now[0] = 5.0
    assert log('speed input', 'speed = -1') is True
    assert log.counts == {'speed input': 4, 'soc input': 3} and log.logged == {'speed input': 2, 'soc input': 1}
    assert log.total == 7 and len(lines) == 3
    assert lines[0].startswith('rejected speed input: speed = nan (1 so far')
    assert lines[2].startswith('rejected speed input: speed = -1 (4 so far')


def test_input_join_reads_joins_and_logs_every_rejection():
    now = [0.0]
    lines = []
    log = RejectionLog(lines.append, throttle_s=5.0, clock=lambda: now[0])
    j = InputJoin({'/p': cdr.pedal, '/o': cdr.odom_motion}, log, what='step', max_pending=2, max_ahead_ns=10 * DT)
    pedal, odom = W.PedalWriter(), W.OdomWriter()
    assert j.add('/p', pedal.write(PedalSample(0, 0.25, 0.0, 1))) is None
    got = j.add('/o', odom.write(VehicleMotion(0, 3.0, 0.0, 1.5)))
    assert set(got) == {'/p', '/o'} and got['/p'].throttle == 0.25 and got['/o'].speed == 3.0
    assert j.last_released == 0 and lines == []
    # a Joy without the contract's two axes: malformed, counted and logged; the join never sees it
    assert j.add('/p', b'\x00\x01\x00\x00' + struct.pack('<iII', 0, DT, 1) + b'\x00' + bytes(3) + struct.pack('<I', 1)
                 + struct.pack('<f', 0.5) + struct.pack('<I', 0)) is None
    assert j.malformed == 1 and lines[-1].startswith('rejected malformed /p: ') and log.counts['malformed /p'] == 1
    # a repeated stamp: late, logged with what it means and where
    assert j.add('/p', pedal.write(PedalSample(0, 0.25, 0.0, 1))) is None
    assert lines[-1].startswith('rejected late stamp: stamped at or before the last joined step')
    assert 'last on /p stamped 0 ns, last joined step 0 ns' in lines[-1]
    # far ahead (more than 10 steps after the last joined one): 'ahead', its own kind, logged at once
    assert j.add('/p', pedal.write(PedalSample(11 * DT, 0.25, 0.0, 1))) is None
    assert lines[-1].startswith('rejected ahead stamp: stamped more than 0.2 s after the last joined step')
    # more than 2 incomplete sets: the oldest goes ('overflow'); the same kind again within 5 s: counted, not logged
    n_lines = len(lines)
    for k in (1, 2, 3, 4):
        j.add('/p', pedal.write(PedalSample(k * DT, 0.25, 0.0, 1)))
    assert j.join.dropped_by_reason['overflow'] == 2 and len(lines) == n_lines + 1
    assert 'more than 2 incomplete step sets: the oldest dropped' in lines[-1]
    assert log.counts == {'malformed /p': 1, 'late stamp': 1, 'ahead stamp': 1, 'overflow stamp': 2}


# ---------------------------------------------------------------------------------------------------- issue 14
def _lockstep_join(**kw):
    kw.setdefault('first_ns', 0)
    kw.setdefault('max_ahead_ns', DT)            # what the lockstep controller uses: the expected step only
    return StampJoin(('p', 'o', 'b', 't'), step_ns=DT, in_order=True, **kw)


def _set(j, stamp, value, topics=('p', 'o', 'b', 't')):
    out = None
    for t in topics:
        got = j.add(t, stamp, (t, value))
        out = got if got is not None else out
    return out


def test_a_forged_set_ahead_cannot_move_the_join():
    """Case 2 of issue 14: four messages stamped 1 s ahead used to complete a set, move the join forward and make
    every real step up to it 'late' (the lockstep run then died)."""
    j = _lockstep_join()
    assert _set(j, 0, 'real') == {t: (t, 'real') for t in 'pobt'}
    assert _set(j, 50 * DT, 'forged') is None and j.dropped_by_reason['ahead'] == 4
    assert j.last_released == 0 and j.expected_ns == DT and j.pending == 0
    for k in range(1, 51):
        assert _set(j, k * DT, 'real') == {t: (t, 'real') for t in 'pobt'}, k    # every real step, real records
        assert j.take_ready() is None
    assert j.last_released == 50 * DT and j.dropped == 4
    # with a window (the recogniser, the realtime controller): it is not each topic's next record, so it is not
    # even buffered, and every real step before it is released with the real records
    w = StampJoin(('p', 'o', 'b', 't'), step_ns=DT, in_order=True, max_skip=5)
    _set(w, 0, 'real')
    assert _set(w, 50 * DT, 'forged') is None and w.last_released == 0 and w.pending == 0
    assert w.dropped_by_reason['ahead'] == 4
    assert all(_set(w, k * DT, 'real') == {t: (t, 'real') for t in 'pobt'} for k in range(1, 51))
    # the same without the trust boundary (the join the nodes had before): the forged set is released at once
    old = StampJoin(('p', 'o', 'b', 't'))
    _set(old, 0, 'real')
    assert _set(old, 50 * DT, 'forged') is not None and old.last_released == 50 * DT


def test_a_flood_of_future_stamps_never_evicts_the_live_step():
    """Case 2, the flood: 5000 future-stamped pedal messages (distinct grid stamps, some off the grid) used to fill
    the buffer and evict the live step through 'drop the oldest'. None is the pedal topic's next record now: none
    is buffered."""
    j = StampJoin(('p', 'o', 'b', 't'), step_ns=DT, in_order=True, max_skip=5, max_pending=100)
    _set(j, 0, 0)
    j.add('o', DT, 'live o')                                      # the live step, incomplete
    for i in range(5000):
        j.add('p', DT * (2 + i % 400) + (i % 3 == 2) * 7, i)      # grid stamps 2..401 steps ahead, some off-grid
    assert j.pending == 1 and DT in j._pending
    n_off = sum(1 for i in range(5000) if i % 3 == 2)
    assert j.dropped_by_reason['off-grid'] == n_off and j.dropped_by_reason['ahead'] == 5000 - n_off
    assert _set(j, DT, 'real', ('p', 'b', 't'))['o'] == 'live o'
    assert j.last_released == DT
    # the buffer's bound: topics running far ahead of a lagging one (the plant's own records, 150 steps ahead of
    # the pedal) fill it; the set farthest ahead goes, never the live step
    for k in range(2, 152):
        for t in ('o', 'b', 't'):
            j.add(t, k * DT, k)
    assert j.pending == 100 and 2 * DT in j._pending and j.dropped_by_reason['overflow'] == 3 * 50   # per record
    got = j.add('p', 2 * DT, 'real pedal')
    assert got['p'] == 'real pedal' and got['o'] == 2
    # lockstep: the flood is not even buffered
    ls = _lockstep_join()
    _set(ls, 0, 0)
    for i in range(5000):
        ls.add('p', DT * (2 + i % 400), i)
    assert ls.pending == 0 and ls.dropped_by_reason['ahead'] == 5000


def test_lockstep_starts_at_the_first_step_and_rejects_what_is_off_the_grid():
    j = _lockstep_join()
    assert _set(j, 10 ** 18, 'forged') is None and j.dropped_by_reason['ahead'] == 4    # before step 0 too
    assert _set(j, DT, 'early') is None and j.dropped_by_reason['ahead'] == 8          # not step 0
    assert _set(j, 0, 'real') is not None and j.take_ready() is None and j.last_released == 0
    assert j.add('p', 2 * DT + 1, 'x') is None and j.dropped_by_reason['off-grid'] == 1
    assert j.add('p', -DT, 'x') is None and j.dropped_by_reason['late'] == 1
    # without a window: a set that completes after step 0 (topics lagging each other) is released right after it
    w = StampJoin(('p', 'o', 'b', 't'), step_ns=DT, in_order=True, first_ns=0)
    assert _set(w, DT, 'early') is None and w.dropped_by_reason['ahead'] == 4      # not the topics' first record
    for t in 'obt':
        w.add(t, 0, 'real')
        w.add(t, DT, 'next')                                       # three topics already at step 1
    assert w.add('p', 0, 'real') is not None and w.take_ready() is None
    assert w.add('p', DT, 'next') == dict.fromkeys('pobt', 'next')


def test_realtime_gives_up_a_step_that_max_skip_complete_sets_wait_behind():
    """A node that starts while the plant runs: its topics' first records may belong to different steps (the first
    complete set is taken, the older incomplete ones dropped); a step that cannot complete while max_skip complete
    sets wait behind it is given up."""
    j = StampJoin(('p', 'o'), step_ns=DT, in_order=True, max_skip=3)
    j.add('p', 5 * DT, 'p5')                                      # the pedal's first record is step 5 ...
    j.add('p', 6 * DT, 'p6')
    got = []
    for k in range(7, 13):                                        # ... the odometry's step 7
        out = _set(j, k * DT, k, ('o', 'p'))
        while out is not None:
            got.append(out['o'][1])
            out = j.take_ready()
    assert got == [7, 8, 9, 10, 11, 12] and j.dropped_by_reason['incomplete'] == 2, (got, j.dropped_by_reason)
    # a topic never jumps: a run of consecutive stamps other than its next one is not followed (a forger's)
    f = StampJoin(('p', 'o'), step_ns=DT, in_order=True, max_skip=3)
    _set(f, 0, 0, ('p', 'o'))
    assert all(f.add('p', (50 + k) * DT, 'forged') is None for k in range(20))
    assert f.dropped_by_reason['ahead'] == 20 and _set(f, DT, 1, ('p', 'o')) == {'p': ('p', 1), 'o': ('o', 1)}
    # lockstep (no max_skip): a step is never given up
    ls = _lockstep_join()
    _set(ls, 0, 0)
    ls.add('p', DT, 'x')
    assert all(ls.add('o', k * DT, k) is None for k in range(2, 20)) and ls.expected_ns == DT
    with pytest.raises(ValueError, match='step_ns'):
        StampJoin(('p',), in_order=True)
