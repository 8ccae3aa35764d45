"""style_recognizer node: pedal + accel + odom (50 Hz) -> style level and estimate once per period T (Eq. 25).

Thin wrapper of :class:`~hev_style_recognizer.tracker.StyleTracker` (the same object the offline tools use, so
the graph and the offline runner give identical levels for identical samples).  The three inputs of a sample are
joined by their integer-ns stamp (``hev_msgs_py.join``); every closed period publishes ``STYLE_LEVEL`` (Int8) and
``STYLE_ESTIMATE`` (Vector3Stamped: x = Delta P, y = level, z = valid samples, stamp = end of the period).

Parameters: the table ``params.PARAMS`` (config/style_recognizer.yaml documents each) and the base rows of
``hev_node_base`` (``wait_for_nodes``: outputs are held back until those nodes are matched).  Invalid samples
(NaN/inf, out of range, stale stamps) are dropped by the tracker; messages the join cannot use (repeated or past
stamps, stamps off the plant's ``dt`` grid or that are not their topic's next step, stamps far in the future) and
malformed messages are dropped before it (``hev_msgs_py.join``: a forged or future-stamped sample can neither move
the join forward nor evict the live one).  Each
kind of rejection is counted in ``rejections`` and logged at once, then at most every 5 s per kind.  A bad
parameter or model file raises ValueError (run_node: one-line error, exit status 2).

Before its subscriptions exist the node runs its per-sample code on a throwaway tracker (``warmup``): the compiled
core's first call in a process (numba loading its cached code) then costs start-up time, not the CPU the realtime
plant and controller need in the first seconds of their clock (issue 28).
"""
from __future__ import annotations

from rclpy.clock import Clock, ClockType

from hev_msgs_py import cdr, cdr_write
from hev_msgs_py import topics as T
from hev_node_base.node import HevNode, run_node

from . import model_io
from .defaults import default_model_path
from .params import PARAMS
from .tracker import StyleTracker
from .warmup import warm_recognizer

#: the inputs of one sample and their CDR readers (hev_msgs_py.cdr)
_INPUTS = {T.PEDAL: cdr.pedal, T.ACCEL: cdr.accel_motion, T.ODOM: cdr.odom_motion}
#: wall time source: the timer that closes periods ticks at T/10, so a level is late by at most T/10
_WALL_TICKS_PER_PERIOD = 10
#: a sample that does not complete while this many complete samples wait behind it is given up (a lost message;
#: with reliable keep-all topics a sample behind an incomplete one cannot complete otherwise): 5 = 0.1 s at 50 Hz
MAX_SKIP = 5
#: estimates held back while outputs are unmatched (wait_for_nodes); 1000 periods = 16 min at T = 1 s
_MAX_PENDING = 1000


class StyleRecognizerNode(HevNode):
    def __init__(self, **kwargs):
        super().__init__('style_recognizer', PARAMS, **kwargs)
        s = self.settings
        self.time_source = s.time_source
        self.model_path = s.model_file or str(default_model_path())
        try:
            model = model_io.load(self.model_path)
            self.tracker = StyleTracker(model, s.period_s, s.idle_speed_mps, s.features)
        except ValueError as exc:
            raise ValueError(f'{self.get_name()} parameters: {exc}') from None
        # before any subscription exists (so before a controller that waits for it can answer the plant's first
        # state): the first sample must not pay the compiled core's first call (warmup)
        self.warmup_s = warm_recognizer(lambda: StyleTracker(model, s.period_s, s.idle_speed_mps, s.features),
                                        _INPUTS, {t: cdr_write.writer(t) for t in _INPUTS}, int(round(s.dt * 1e9)))
        self._drop_seen = {}
        self._warned = 0
        self._pending = []
        self.published = 0
        self.send_level = self.contract_output(T.STYLE_LEVEL)
        self.send_estimate = self.contract_output(T.STYLE_ESTIMATE)
        # only the plant's steps (its dt grid), in order: a forged or future-stamped sample cannot move the join
        # forward or evict the live one (hev_msgs_py.join); a step MAX_SKIP complete samples wait behind is given up
        self.join_inputs(_INPUTS, self._on_sample, what='sample', step_ns=int(round(s.dt * 1e9)), in_order=True,
                         max_skip=MAX_SKIP)
        self._wall_clock = None
        if s.time_source == 'wall':
            self._wall_clock = Clock(clock_type=ClockType.SYSTEM_TIME)
            self.create_timer(self.tracker.period_s / _WALL_TICKS_PER_PERIOD, self._on_wall_timer,
                              clock=self._wall_clock)
        if self.wait_for_nodes:
            self.create_timer(0.1, self._flush_pending)
        self.get_logger().info(
            f'model {self.model_path}: features {",".join(self.tracker.features)}, T = {self.tracker.period_s:g} s, '
            f'idle below {self.tracker.idle_speed_mps:g} m/s, time source {s.time_source} '
            f'(warm-up {self.warmup_s * 1e3:.0f} ms)')

    # ------------------------------------------------------------------ inputs
    def _on_sample(self, got: dict):
        p, a, o = got[T.PEDAL], got[T.ACCEL], got[T.ODOM]
        assign = None if self._wall_clock is None else self._wall_clock.now().nanoseconds
        out = self.tracker.add(p.stamp_ns, p.throttle, a.accel, o.speed, p.brake, assign)
        if self.tracker.dropped > self._warned:
            self._log_dropped(p, a, o)
        if out:
            self._publish(out)

    def _log_dropped(self, p, a, o):
        """Log the samples the tracker dropped since the last call, per reason (throttled per reason)."""
        self._warned = self.tracker.dropped
        for reason, n in self.tracker.dropped_by_reason.items():
            d = n - self._drop_seen.get(reason, 0)
            if d:
                self.rejections(f'{reason} sample', f'throttle {p.throttle!r}, brake {p.brake!r}, accel {a.accel!r}, '
                                f'speed {o.speed!r} at t = {p.stamp_ns / 1e9:.2f} s', d)
                self._drop_seen[reason] = n

    def _on_wall_timer(self):
        out = self.tracker.advance(self._wall_clock.now().nanoseconds)
        if out:
            self._publish(out)

    # ------------------------------------------------------------------ outputs
    def _publish(self, estimates):
        self._pending.extend(estimates)
        if len(self._pending) > _MAX_PENDING:
            del self._pending[:len(self._pending) - _MAX_PENDING]
        self._flush_pending()

    def _flush_pending(self):
        if not self._pending or self.unmatched_outputs():
            return
        for est in self._pending:
            self.send_level(est.level)
            self.send_estimate(est)
            self.published += 1
        self._pending.clear()


def main(args=None):
    raise SystemExit(run_node(StyleRecognizerNode, args))


if __name__ == '__main__':
    main()
