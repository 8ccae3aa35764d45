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
    assert j.dropped_by_reason == {'late': 0, 'incomplete': 1, 'ahead': 0, 'overflow': 0}
    assert j.add('a', 10, 3) is None and j.dropped_by_reason['late'] == 1
    assert j.add('a', 111, 4) is None and j.dropped_by_reason['ahead'] == 1
    assert j.add('a', 110, 5) is None and j.pending == 1     # exactly at the window edge: kept
    for st in (11, 12, 13):
        j.add('a', st, st)
    assert j.pending == 3 and j.dropped_by_reason['overflow'] == 1 and 11 not in j._pending   # the oldest went
    assert j.pending_high == 3
    assert j.add('a', 12, 'again') is None and j.duplicates == 1
    assert j.add('b', 13, 'b13') == {'a': 13, 'b': 'b13'}    # 12 (older) dropped, 110 (within 13 + 100) kept
    assert j.dropped_by_reason == {'late': 1, 'incomplete': 2, 'ahead': 1, 'overflow': 1}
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
