"""Issue 14 case 10: the tests' waits are on progress. A wait that keeps seeing progress outlasts its timeout (a
slow machine that advances never fails it); one that sees none fails after the timeout; a livelock fails at the
cap."""
import itertools
import time

import pytest

from waits import PROGRESS_CAP, spin_progress


def test_a_slow_but_progressing_wait_outlasts_its_timeout():
    t0 = time.monotonic()
    steps = itertools.count()
    state = {'k': 0}

    def spin():
        time.sleep(0.01)
        state['k'] = next(steps) // 2           # one step every 20 ms
    spin_progress(spin, lambda: state['k'] >= 25, 0.1, 'steps', progress=lambda: state['k'])
    assert time.monotonic() - t0 > 0.3          # 3x the timeout: it would have failed on a fixed deadline


def test_a_stalled_wait_fails_and_says_where_it_stood():
    with pytest.raises(TimeoutError, match=r'without progress \(at 3\).*waiting for the plant'):
        spin_progress(lambda: time.sleep(0.01), lambda: False, 0.1, 'the plant', progress=lambda: 3)
    with pytest.raises(TimeoutError, match=r'timed out after 0.1 s waiting for x'):
        spin_progress(lambda: time.sleep(0.01), lambda: False, 0.1, 'x')


def test_a_livelock_fails_at_the_cap():
    n = itertools.count()
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match='in all'):
        spin_progress(lambda: time.sleep(0.005), lambda: False, 0.02, 'ever', progress=lambda: next(n))
    assert time.monotonic() - t0 >= PROGRESS_CAP * 0.02
