"""Warm-up of the recogniser's per-sample code before its subscriptions exist (pure Python: no rclpy).

The first call of a code path costs more than the next ones: the compiled core (numba) loads its cached machine
code and its target's registries on the first call of a process (about 0.7 s of CPU here), CPython specialises its
bytecode on the first executions. A node that pays that at its first message pays it on the graph's time: in a
lockstep run the controller waits for the level of the first period, and every node of the graph starts at once on
a machine with fewer cores than processes. So the node runs a THROWAWAY tracker (same model, period and features,
its own state: the node's tracker is untouched) through the paths a run takes -- driving, braking, standstill, a
period closed by a sample and one closed by the clock -- and, if given, the contract's readers on bytes from the
plant's writers, before its subscriptions exist.
"""
from __future__ import annotations

import time

from hev_msgs_py import topics as T
from hev_msgs_py.data import PedalSample, VehicleMotion

__all__ = ['warm_recognizer', 'WARM_SAMPLES']

#: samples of the warm-up at the plant's step: 2.5 periods of 1 s at 50 Hz (Eq. 25's T = 1 s is the shipped period;
#: any period the node is given closes at least once in 2.5 s of samples for T <= 2.5 s, and a longer one is closed
#: by the clock below)
WARM_SAMPLES = 125


def warm_recognizer(make_tracker, readers=None, writers=None, dt_ns: int = 20_000_000) -> float:
    """Feed ``make_tracker()`` (a new StyleTracker) WARM_SAMPLES samples of driving, braking and standstill, then
    close a period by the clock (``advance``); if given, pass each sample through the contract's ``readers``
    ({topic: cdr reader} of pedal, accel, odom) on bytes from ``writers`` ({topic: writer}); returns the wall time it
    took [s]."""
    t0 = time.perf_counter()
    tracker = make_tracker()
    stamp = 0
    for k in range(WARM_SAMPLES):
        stamp = k * dt_ns
        phase = k % 50                     # accelerate, brake, stand still: the three kinds of sample a period has
        throttle, brake = (0.6, 0.0) if phase < 25 else ((0.0, 0.4) if phase < 40 else (0.0, 0.0))
        speed = 0.0 if phase >= 40 else 0.2 * phase
        accel = 0.8 if phase < 25 else (-1.0 if phase < 40 else 0.0)
        if readers and writers:
            recs = {T.PEDAL: PedalSample(stamp, throttle, brake, 0),
                    T.ACCEL: VehicleMotion(stamp, speed, accel, 0.1 * k),
                    T.ODOM: VehicleMotion(stamp, speed, accel, 0.1 * k)}
            for topic, reader in readers.items():
                w = writers.get(topic)
                if w is not None:
                    reader(w.write(recs[topic]))
        tracker.add(stamp, throttle, accel, speed, brake)
    tracker.advance(stamp + int(round(tracker.period_s * 1e9)) * 2)
    return time.perf_counter() - t0
