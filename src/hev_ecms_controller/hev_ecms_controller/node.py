"""ecms_controller node: pedal + vehicle/battery/powertrain state + style level -> torque command.

Thin wrapper of the pure-Python core (``EcmsController``): topic I/O, the lockstep synchronisation and the
realtime watchdog live here, every decision lives in the core.

Lockstep (``time_mode: lockstep``): the inputs of plant step k (pedal, odom, battery, powertrain, all stamped
k * dt in integer ns) are joined by stamp; the command for step k carries the same stamp, and the plant advances
only when it has it. A style level published for the period that ends at t = jT is applied from the first step
whose stamp is >= jT, in every run, whatever the DDS delivery order: before answering that step the controller
waits for the recogniser's estimate stamped jT (``style_sync``; at most ``style_timeout_s`` of wall time).

A recogniser that stops or dies mid-run (its estimate misses that deadline, or its publisher disappears) degrades the
controller to constant-EF ECMS: the level is treated as 0 (Eq. 30 gives s = s0, Eq. 31 no style overload) and the
controller stops waiting at period boundaries; this is logged once. The first estimate that arrives again resumes
the style adaptation (logged once), and the controller waits at boundaries again. In realtime mode the same happens
when the newest estimate is older than ``period_s + style_timeout_s``.

Realtime (``time_mode: realtime``): every complete input set is answered with the latest level; a watchdog timer
checks the age of the newest input and, past ``input_max_age_s``, publishes the safe command (no engine traction,
no motor torque, friction brake as last demanded) and logs it. Only joined input sets count as inputs for that
age: messages that are rejected (stale or far-future stamps, malformed) do not keep a dead plant looking alive.

Hostile or broken inputs (issue 9): a non-finite / out-of-range field is replaced by its last valid value
(``safety.InputGuard``: the step is still answered); a message that breaks the contract's layout is dropped;
stamps the join cannot use (repeated, past, more than 10 s ahead, a flood of incomplete stamps) are dropped with
bounded memory (``StampJoin``); a style estimate with a level that is not an integer in -3..3, a non-finite field or
(lockstep) a stamp off the period grid or more than two periods ahead is rejected. Every rejection is counted in
``rejections`` (per kind) and logged at once, then at most every 5 s per kind.
"""
from __future__ import annotations

import dataclasses
import math
import time

from hev_msgs_py import cdr
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import TorqueCommand
from hev_msgs_py.node_utils import HevNode, RejectionLog, StampJoin, run_node

from .config import EcmsParams
from .ecms import EcmsController

_INPUTS = (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN)
# Odometry and Joy are taken serialized and read with hev_msgs_py.cdr (deserializing an Odometry alone costs ~60 us
# per step, on the lockstep's critical path); battery and powertrain states are deserialized as usual
# Every input is taken serialized and read with hev_msgs_py.cdr (rclpy's deserializer costs 20-80 us per message
# here, on the lockstep's critical path; the cdr readers give the same records for 2-3 us)
_RAW = (T.ODOM, T.PEDAL, T.BATTERY, T.POWERTRAIN)


def _powertrain(raw):
    """The powertrain state, with a non-finite gear position read as gear 0: the InputGuard rejects it and holds
    the last valid gear, so the step is still answered (int(round(nan/inf)) would raise)."""
    return cdr.powertrain(raw, nonfinite_gear=0.0)


_READ = {T.PEDAL: cdr.pedal, T.ODOM: cdr.odom_motion, T.BATTERY: cdr.battery, T.POWERTRAIN: _powertrain}
#: complete input sets waiting to be answered (lockstep: for a style estimate; both modes: until the outputs are
#: matched): a lockstep plant sends one step at a time (<= 2 wait), so 1000 sets (20 s at 50 Hz) is only reached by
#: a flood; beyond it the oldest set is dropped unanswered (counted in ``rejections['overflow ready']``, logged)
_MAX_READY = 1000
#: lockstep: a style estimate is accepted up to 2 periods after the period of the newest joined input step. The
#: recogniser closes a period on the first sample of the next one, which the plant publishes only after the
#: controller has joined the step before it, so a real estimate is at most one step ahead; a farther stamp (e.g.
#: 1e18 ns) would never be used and only fill ``_estimates``, which stays below max_ahead / period_s + 3 entries
_EST_AHEAD_PERIODS = 2
#: what a StampJoin drop reason means, for the log
_JOIN_WHY = {
    'late': 'input stamped at or before the last joined step (a repeated or past stamp)',
    'incomplete': 'incomplete input set(s) given up (older than a joined step, or too far after it)',
    'ahead': f'input stamped more than {StampJoin.MAX_AHEAD_NS / 1e9:g} s after the last joined step',
    'overflow': f'more than {StampJoin.MAX_PENDING} incomplete input sets: the oldest dropped',
    'duplicate': 'a second message of a topic for a stamp still pending (it replaces the first)',
}

#: node-level parameters (not part of the core's EcmsParams); name -> (default, description)
NODE_PARAMS = {
    'vehicle_config': ('', "vehicle YAML; '' = config/vehicles/city_bus_18t.yaml"),
    'time_mode': ('lockstep', 'lockstep | realtime'),
    'style_sync': (True, 'lockstep: wait for the style estimate of each finished period before going on'),
    'style_timeout_s': (5.0, 'wall time a style estimate may be late before the controller degrades to level 0'),
    'period_s': (1.0, "the recogniser's period T (Eq. 25), where the style may change"),
    'input_max_age_s': (0.2, 'realtime watchdog: inputs older than this -> safe command'),
}


class EcmsControllerNode(HevNode):
    def __init__(self, **kwargs):
        super().__init__('ecms_controller', **kwargs)
        from rcl_interfaces.msg import ParameterDescriptor
        from hev_powertrain import params as P
        # dynamic typing: every value is validated here / by EcmsParams (an int for a float, -p s0:=3, is accepted;
        # a bad value gives "ecms_controller parameters: key ..., got ..., expected ..." instead of a type error)
        dyn = lambda desc='': ParameterDescriptor(description=desc, dynamic_typing=True)  # noqa: E731
        for name, (default, desc) in NODE_PARAMS.items():
            self.declare_parameter(name, default, dyn(desc))
        core_defaults = EcmsParams()
        for f in dataclasses.fields(EcmsParams):
            self.declare_parameter(f.name, getattr(core_defaults, f.name), dyn())
        p = {}
        for f in dataclasses.fields(EcmsParams):
            v = self.get_parameter(f.name).value
            if isinstance(getattr(core_defaults, f.name), float) and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            p[f.name] = v
        self.params = EcmsParams.from_dict(p, source='ecms_controller parameters')
        from hev_powertrain.config import load_vehicle
        N = 'ecms_controller'
        vc = P.string(N, 'vehicle_config', self.get_parameter('vehicle_config').value,
                      "a path string ('' = config/vehicles/city_bus_18t.yaml)")
        self.time_mode = P.choice(N, 'time_mode', self.get_parameter('time_mode').value, ('lockstep', 'realtime'))
        self.style_sync = P.boolean(N, 'style_sync', self.get_parameter('style_sync').value)
        self.style_timeout = P.number(N, 'style_timeout_s', self.get_parameter('style_timeout_s').value, 0.0, 3600.0,
                                      lo_open=True, unit='s')
        period_s = P.number(N, 'period_s', self.get_parameter('period_s').value, 0.0, 60.0, lo_open=True, unit='s')
        self.period_ns = int(round(period_s * 1e9))
        self.max_age = P.number(N, 'input_max_age_s', self.get_parameter('input_max_age_s').value, 0.0, 3600.0,
                                lo_open=True, unit='s')
        self.vehicle = load_vehicle(vc or None)
        self.core = EcmsController(self.vehicle, self.params)

        self.join = StampJoin(_INPUTS)
        #: rejected inputs by kind (field, join reason, estimate problem), each logged throttled per kind
        self.rejections = RejectionLog(self.get_logger().warning)
        self.estimates_rejected = 0
        self._guard_seen = {}
        self._join_reported = 0
        self._ready: list[dict] = []        # complete input sets waiting to be answered (lockstep order)
        self._estimates: dict[int, object] = {}
        self._last_period = 0               # index of the period of the last answered step
        self._wait_since = None
        self._last_input_wall = None
        self._last_brake_demand = 0.0
        self._stale = False
        self.answered = 0
        self.malformed = 0
        self._outputs_ok = False
        self.style_timeouts = 0
        self.style_degraded = False         # True while the recogniser is silent or gone (level treated as 0)
        self.degradations = 0               # how many times it degraded (each logged once)
        self._last_estimate_wall = None
        self._uses_style = self.core.strategy.uses_style

        self.pub_cmd = self.contract_publisher(T.TORQUE_CMD)
        self.pub_ef = self.contract_publisher(T.EQUIVALENCE_FACTOR)
        self.pub_mode = self.contract_publisher(T.MODE)
        self._cmd_msg = T.spec(T.TORQUE_CMD).msg_class()()
        self._ef_msg = T.spec(T.EQUIVALENCE_FACTOR).msg_class()()
        self._mode_msg = T.spec(T.MODE).msg_class()()
        for topic in _INPUTS:
            self.contract_subscription(topic, lambda m, t=topic: self._on_input(t, m), raw=(topic in _RAW))
        self.contract_subscription(T.STYLE_ESTIMATE, self._on_estimate)
        self.create_timer(0.05, self._on_timer)
        self.get_logger().info(f'strategy {self.params.strategy}, s0 = {self.core.s0:.4f} '
                               f'({self.core.s0_info.get("source")}), {self.time_mode}')

    # ------------------------------------------------------------------ inputs
    def _on_input(self, topic, msg):
        try:
            rec = _READ[topic](msg)
        except (ValueError, OverflowError, TypeError) as exc:   # breaks the contract's layout: counted, not fatal
            self.malformed += 1
            self.rejections(f'malformed {topic}', str(exc))
            return
        join = self.join
        done = join.add(topic, rec.stamp_ns, rec)
        if join.dropped + join.duplicates != self._join_reported:
            self._log_join(topic, rec.stamp_ns)
        if done is not None:
            # the watchdog's input age: only joined sets count (rejected messages keep nothing alive)
            self._last_input_wall = time.monotonic()
            if len(self._ready) >= _MAX_READY:
                del self._ready[0]
                self.rejections('overflow ready', f'more than {_MAX_READY} input sets waiting to be answered: '
                                'the oldest dropped unanswered')
            self._ready.append(done)
            self._answer()

    def _log_join(self, topic, stamp):
        join = self.join
        for reason, n in join.new_rejections().items():
            self.rejections(f'{reason} stamp', f'{_JOIN_WHY[reason]}; last on {topic} stamped {stamp} ns, '
                            f'last joined step {join.last_released} ns', n)
        self._join_reported = join.dropped + join.duplicates

    def _check_estimate(self, msg):
        """The style estimate as a StyleEstimate, or None when it is rejected (counted, logged per kind throttled):
        a level that is not an integer in -3..3, a non-finite Delta P or sample count, and in lockstep a stamp
        that is not on a period boundary or is more than _EST_AHEAD_PERIODS after the newest joined input."""
        v = msg.vector
        stamp = C.stamp_ns(msg.header.stamp)
        y = v.y
        kind = 'style estimate'
        if not -3.0 <= y <= 3.0 or y != int(y):          # NaN and +-inf fail the range
            why = f'level {y!r}, expected an integer in -3..3'
        elif not (math.isfinite(v.x) and math.isfinite(v.z) and v.z >= 0.0):
            why = f'Delta P {v.x!r} / valid samples {v.z!r}, expected finite numbers (samples >= 0)'
        elif self.time_mode == 'lockstep' and stamp % self.period_ns:
            kind, why = 'style estimate stamp', f'not on a period boundary (period_s {self.period_ns / 1e9:g} s)'
        elif self.time_mode == 'lockstep' and stamp > (self.join.last_released // self.period_ns
                                                       + _EST_AHEAD_PERIODS) * self.period_ns:
            kind, why = 'style estimate stamp', (f'more than {_EST_AHEAD_PERIODS} periods after the newest input '
                                                 f'(stamped {self.join.last_released} ns)')
        else:
            return C.style_estimate_from_msg(msg)
        self.estimates_rejected += 1
        self.rejections(kind, f'estimate stamped {stamp} ns: {why}')
        return None

    def _on_estimate(self, msg):
        est = self._check_estimate(msg)
        if est is None:
            return
        self._last_estimate_wall = time.monotonic()
        if self.style_degraded:
            self._resume(est)
        if self.time_mode == 'realtime':
            self.core.set_style_level(est.level)
            return
        if est.stamp_ns > self._last_period * self.period_ns:   # an older one could never be used
            self._estimates[est.stamp_ns] = est
        self._answer()

    def _degrade(self, why: str):
        """The recogniser is silent or gone: constant-EF ECMS (level 0) until its estimates come back."""
        self.style_degraded = True
        self.degradations += 1
        self.core.set_style_level(0)
        self.get_logger().warning(f'{why}: degrading to constant-EF ECMS (style level treated as 0) until style '
                                  'estimates return')

    def _resume(self, est):
        self.style_degraded = False
        self.core.set_style_level(est.level)     # the newest information, whatever period it closes
        self.get_logger().info(f'style estimates are back (level {est.level:+d} for the period ending at '
                               f'{est.stamp_ns / 1e9:.2f} s): style adaptation resumed')

    def _recogniser_present(self) -> bool:
        return self.style_sync and self.count_publishers(T.STYLE_ESTIMATE) > 0

    def _answer(self):
        while self._ready:
            if not self._outputs_ok:
                if self.unmatched_outputs() or self.unmatched_inputs():
                    return                    # the timer retries once every waited-for peer is matched
                self._outputs_ok = True
            s = self._ready[0]
            stamp = s[T.PEDAL].stamp_ns
            if self.time_mode == 'lockstep':
                period = stamp // self.period_ns
                if period > self._last_period:
                    boundary = period * self.period_ns
                    est = self._estimates.pop(boundary, None)
                    if est is None and self.style_sync and not self.style_degraded:
                        if not self._recogniser_present():
                            if self._last_estimate_wall is not None:   # it was there and is gone
                                self._degrade(f'the style recogniser is gone (no publisher of {T.STYLE_ESTIMATE})'
                                              f' at t={boundary / 1e9:.2f} s')
                        else:
                            if self._wait_since is None:
                                self._wait_since = time.monotonic()
                            if time.monotonic() - self._wait_since < self.style_timeout:
                                return            # wait for the level of the period that just ended
                            self.style_timeouts += 1
                            self._degrade(f'no style estimate for the period ending at {boundary / 1e9:.2f} s '
                                          f'within {self.style_timeout:.1f} s')
                    if est is not None:
                        self.core.set_style_level(est.level)
                    for old in [k for k in self._estimates if k < boundary]:
                        del self._estimates[old]
                    self._last_period = period
                    self._wait_since = None
            self._ready.pop(0)
            self._respond(s, stamp)

    def _respond(self, s, stamp):
        ped, mot, bat, pt = s[T.PEDAL], s[T.ODOM], s[T.BATTERY], s[T.POWERTRAIN]
        r = self.core.step(ped.throttle, ped.brake, mot.speed, pt.gear, bat.soc)
        self._last_brake_demand = r.t_brake_demand_wheel
        self._publish(TorqueCommand(stamp, r.t_engine, r.t_motor, r.t_friction_brake_wheel, r.engine_on),
                      r.ef, r.mode)
        self.answered += 1
        if r.input_rejected:
            self._log_guard(s, stamp)

    def _log_guard(self, s, stamp):
        """Log the fields the InputGuard rejected at this step, per field (throttled per field)."""
        ped, mot, bat, pt = s[T.PEDAL], s[T.ODOM], s[T.BATTERY], s[T.POWERTRAIN]
        got = {'throttle': ped.throttle, 'brake': ped.brake, 'speed': mot.speed, 'gear': pt.gear, 'soc': bat.soc,
               'level': self.core.level}
        counts = self.core.guard.counts
        for field, n in counts.items():
            d = n - self._guard_seen.get(field, 0)
            if d:
                self.rejections(f'{field} input', f'{field} = {got[field]!r} at t={stamp / 1e9:.2f} s '
                                '(holding the last valid value)', d)
        self._guard_seen = dict(counts)

    def _publish(self, cmd: TorqueCommand, ef: float, mode: int):
        w = self._publish_writers()
        if w is not None:       # CDR bytes (hev_msgs_py.cdr_write): 15-30 % less CPU than messages (bench_publish)
            self.pub_cmd.publish(w[T.TORQUE_CMD].write(cmd))
            self.pub_ef.publish(w[T.EQUIVALENCE_FACTOR].write(ef))
            self.pub_mode.publish(w[T.MODE].write(mode))
            return
        self.pub_cmd.publish(C.fill_command(self._cmd_msg, cmd))
        self._ef_msg.data = float(ef)
        self.pub_ef.publish(self._ef_msg)
        self._mode_msg.data = int(mode)
        self.pub_mode.publish(self._mode_msg)

    def _publish_writers(self):
        """The CDR writers of the published topics (same bytes as the filled messages, test/msgs/test_cdr_write.py),
        made on first use; None = publish message objects (environment HEV_CDR_PUBLISH=0)."""
        try:
            return self._cdr_writers
        except AttributeError:
            from hev_msgs_py import cdr_write
            self._cdr_writers = cdr_write.controller_writers() if cdr_write.enabled() else None
            return self._cdr_writers

    def _on_timer(self):
        if self.time_mode == 'lockstep':
            if self._ready:
                self._answer()                # style deadline or downstream matching may have passed
            return
        if self._last_input_wall is None:
            return
        now = time.monotonic()
        if (self._uses_style and self.style_sync and not self.style_degraded and self._last_estimate_wall is not None
                and now - self._last_estimate_wall > self.period_ns / 1e9 + self.style_timeout):
            self._degrade(f'no style estimate for {now - self._last_estimate_wall:.1f} s (period '
                          f'{self.period_ns / 1e9:g} s + style_timeout_s {self.style_timeout:g} s)')
        age = now - self._last_input_wall
        if age > self.max_age:
            if not self._stale:
                self.get_logger().warning(f'inputs are {age:.2f} s old (> {self.max_age} s): safe command '
                                          '(no engine traction, no motor torque, friction brake as demanded)')
            self._stale = True
            self._publish(TorqueCommand(0, 0.0, 0.0, self._last_brake_demand, False), self.core.strategy.ef(
                self.params.soc_ref, self.core.level), 0)
        elif self._stale:
            self._stale = False
            self.get_logger().info('inputs fresh again')


def main(args=None):
    raise SystemExit(run_node(EcmsControllerNode, args))


if __name__ == '__main__':
    main()
