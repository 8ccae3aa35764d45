"""Waiting on progress in tests (issue 14 case 10): a test never fails only because the machine is slow.

``spin_progress`` is every wait of the graph tests (conftest ``ros.spin_until``, integration_helpers): with a
``progress`` callable (a step count, a message count, a stamp) its timeout is a STALL timeout: the wait fails only
after that long without progress, under a generous overall cap (``PROGRESS_CAP`` x timeout) so that a livelock
still fails.
"""
from __future__ import annotations

import time

__all__ = ['PROGRESS_CAP', 'spin_progress', 'wait_process']

#: a wait on progress gives up after this many times its stall timeout in all (a generous cap, never hit by a graph
#: that advances: it is there so that a livelock still fails)
PROGRESS_CAP = 20


def spin_progress(spin_once, predicate, timeout: float, what: str, progress=None):
    """``spin_once()`` until ``predicate()``; TimeoutError after ``timeout`` s, or with ``progress`` after ``timeout``
    s in which ``progress()`` did not change (at most PROGRESS_CAP x timeout in all)."""
    t0 = time.monotonic()
    last_change, seen = t0, (progress() if progress is not None else None)
    while not predicate():
        now = time.monotonic()
        if progress is not None:
            p = progress()
            if p != seen:
                seen, last_change = p, now
        if now - last_change > timeout or now - t0 > PROGRESS_CAP * timeout:
            how = (f'{now - last_change:.1f} s without progress (at {seen!r}), {now - t0:.1f} s in all'
                   if progress is not None else f'{timeout:.1f} s')
            raise TimeoutError(f'timed out after {how} waiting for {what}')
        spin_once()


def wait_process(proc, timeout: float, what: str, progress) -> int:
    """Wait for the subprocess ``proc`` to exit; TimeoutError when ``progress()`` (e.g. the size of its log: the
    plant logs its start and progress lines) has not changed for ``timeout`` s (at most PROGRESS_CAP x timeout in
    all). Returns its exit code."""
    spin_progress(lambda: time.sleep(0.1), lambda: proc.poll() is not None, timeout, what, progress)
    return proc.returncode
