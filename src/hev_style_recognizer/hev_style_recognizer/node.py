"""style_recognizer node: pedal + accel + odom (50 Hz) -> style level and estimate once per period T (Eq. 25).

Thin wrapper of :class:`~hev_style_recognizer.tracker.StyleTracker` (the same object the offline tools use, so
the graph and the offline runner give identical levels for identical samples).  The three inputs of a sample are
joined by their integer-ns stamp (``StampJoin``); every closed period publishes ``STYLE_LEVEL`` (Int8) and
``STYLE_ESTIMATE`` (Vector3Stamped: x = Delta P, y = level, z = valid samples, stamp = end of the period).

Parameters (config/style_recognizer.yaml documents each): ``model_file``, ``period_s``, ``idle_speed_mps``,
``features``, ``time_source`` ('stamp': periods from the message stamps -- simulation time, deterministic in
lockstep; 'wall': the system clock, a timer closes the periods and samples belong to the period of their
receipt), and ``wait_for_nodes`` (HevNode: outputs are held back until those nodes are matched).
Invalid samples (NaN/inf, out of range, stale stamps) are dropped by the tracker; messages the join cannot use
(repeated or past stamps, stamps far in the future, a flood of incomplete stamps: see ``StampJoin``) and malformed
messages are dropped before it.  Each kind of rejection is counted in ``rejections`` and logged at once, then at
most every 5 s per kind (``RejectionLog``).  A bad parameter or model file raises ValueError (run_node: one-line
error, exit status 2).
"""
from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType

from hev_msgs_py import cdr
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.node_utils import HevNode, RejectionLog, StampJoin, run_node

from . import model_io
from .defaults import default_model_path
from .tracker import StyleTracker

NODE_NAME = 'style_recognizer'
_INPUTS = (T.PEDAL, T.ACCEL, T.ODOM)
# every input arrives serialized and only the few fields used are read (hev_msgs_py.cdr, tested against rclpy's
# deserializer): deserializing them into Python messages cost more than the rest of this node's work per sample
_READ = {T.PEDAL: cdr.pedal, T.ACCEL: cdr.accel_motion, T.ODOM: cdr.odom_motion}
TIME_SOURCES = ('stamp', 'wall')
#: name -> (default, description); the same values as config/style_recognizer.yaml
PARAMS = {
    'model_file': ('', "style model JSON; '' = the shipped config/style_model.json"),
    'period_s': (1.0, 'update period T [s] of Eq. 25 (paper: 1 s)'),
    'idle_speed_mps': (0.5, 'a period whose mean speed is below this is idle -> level 0 [m/s]'),
    'features': ('', "comma-separated feature list; '' = the model's (a list must equal the model's)"),
    'time_source': ('stamp', "'stamp' (message stamps, sim time) | 'wall' (system clock, receipt time)"),
}
#: wall time source: the timer that closes periods ticks at T/10, so a level is late by at most T/10
_WALL_TICKS_PER_PERIOD = 10
#: estimates held back while outputs are unmatched (wait_for_nodes); 1000 periods = 16 min at T = 1 s
_MAX_PENDING = 1000
#: what a StampJoin drop reason means, for the log
_JOIN_WHY = {
    'late': 'sample stamped at or before the last joined one (a repeated or past stamp)',
    'incomplete': 'incomplete sample set(s) given up (older than a joined sample, or too far after it)',
    'ahead': f'sample stamped more than {StampJoin.MAX_AHEAD_NS / 1e9:g} s after the last joined one',
    'overflow': f'more than {StampJoin.MAX_PENDING} incomplete sample sets: the oldest dropped',
    'duplicate': 'a second message of a topic for a stamp still pending (it replaces the first)',
}


class StyleRecognizerNode(HevNode):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._configure()
        except ValueError:
            self.destroy_node()
            raise

    # ------------------------------------------------------------------ set-up
    def _param(self, name):
        return self.get_parameter(name).value

    def _configure(self):
        for name, (default, desc) in PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=desc, dynamic_typing=True))
        model_file = self._param('model_file')
        if not isinstance(model_file, str):
            raise ValueError(f"{NODE_NAME} parameter 'model_file': got {model_file!r}, expected a path string")
        period_s = self._number('period_s')
        idle = self._number('idle_speed_mps')
        features = self._param('features')
        if not isinstance(features, str):
            raise ValueError(f"{NODE_NAME} parameter 'features': got {features!r}, expected a comma-separated "
                             'string')
        ts = self._param('time_source')
        if ts not in TIME_SOURCES:
            raise ValueError(f"{NODE_NAME} parameter 'time_source': got {ts!r}, expected one of "
                             f"{', '.join(TIME_SOURCES)}")
        self.time_source = ts
        self.model_path = model_file or str(default_model_path())
        model = model_io.load(self.model_path)
        try:
            self.tracker = StyleTracker(model, period_s, idle, features)
        except ValueError as exc:
            raise ValueError(f'{NODE_NAME} parameter {exc}') from None

        self.join = StampJoin(_INPUTS)
        #: rejected inputs by kind (tracker drop reason, join reason, malformed topic), logged throttled per kind
        self.rejections = RejectionLog(self.get_logger().warning)
        self._join_reported = 0
        self._drop_seen = {}
        self.malformed = 0
        self._warned = 0
        self._pending = []
        self.published = 0
        self.pub_level = self.contract_publisher(T.STYLE_LEVEL)
        self.pub_estimate = self.contract_publisher(T.STYLE_ESTIMATE)
        self._level_msg = T.spec(T.STYLE_LEVEL).msg_class()()
        self._est_msg = T.spec(T.STYLE_ESTIMATE).msg_class()()
        for topic in _INPUTS:
            self.contract_subscription(topic, lambda m, t=topic: self._on_input(t, m), raw=True)
        self._wall_clock = None
        if ts == 'wall':
            self._wall_clock = Clock(clock_type=ClockType.SYSTEM_TIME)
            self.create_timer(self.tracker.period_s / _WALL_TICKS_PER_PERIOD, self._on_wall_timer,
                              clock=self._wall_clock)
        if self.wait_for_nodes:
            self.create_timer(0.1, self._flush_pending)
        self.get_logger().info(
            f'model {self.model_path}: features {",".join(self.tracker.features)}, T = {self.tracker.period_s:g} s, '
            f'idle below {self.tracker.idle_speed_mps:g} m/s, time source {ts}')

    def _number(self, name):
        v = self._param(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{NODE_NAME} parameter '{name}': got {v!r}, expected a finite number")
        return float(v)

    # ------------------------------------------------------------------ inputs
    def _on_input(self, topic, msg):
        try:
            rec = _READ[topic](msg)
        except (ValueError, OverflowError, TypeError) as exc:     # ContractError: e.g. a Joy without two axes
            self.malformed += 1
            self.rejections(f'malformed {topic}', str(exc))
            return
        join = self.join
        got = join.add(topic, rec.stamp_ns, rec)
        if join.dropped + join.duplicates != self._join_reported:
            for reason, n in join.new_rejections().items():
                self.rejections(f'{reason} stamp', f'{_JOIN_WHY[reason]}; last on {topic} stamped {rec.stamp_ns} '
                                f'ns, last joined {join.last_released} ns', n)
            self._join_reported = join.dropped + join.duplicates
        if got is None:
            return
        p, a, o = got[T.PEDAL], got[T.ACCEL], got[T.ODOM]
        assign = None if self._wall_clock is None else self._wall_clock.now().nanoseconds
        out = self.tracker.add(p.stamp_ns, p.throttle, a.accel, o.speed, p.brake, assign)
        dropped = self.tracker.dropped
        if dropped > self._warned:
            self._warned = dropped
            for reason, n in self.tracker.dropped_by_reason.items():
                d = n - self._drop_seen.get(reason, 0)
                if d:
                    self.rejections(f'{reason} sample', f'throttle {p.throttle!r}, brake {p.brake!r}, accel '
                                    f'{a.accel!r}, speed {o.speed!r} at t = {p.stamp_ns / 1e9:.2f} s', d)
                    self._drop_seen[reason] = n
        if out:
            self._publish(out)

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
            self._level_msg.data = int(est.level)
            self.pub_level.publish(self._level_msg)
            self.pub_estimate.publish(C.fill_style_estimate(self._est_msg, est))
            self.published += 1
        self._pending.clear()


def main(args=None):
    raise SystemExit(run_node(StyleRecognizerNode, args))


if __name__ == '__main__':
    main()
