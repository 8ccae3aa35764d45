"""plant_sim node: the hybrid city bus and its driver on a drive cycle, publishing the contract's state topics.

Thin wrapper of ``PlantLoop`` (lead vehicle + driver + plant, pure Python).

``time_mode: lockstep`` (default): sim time. The node publishes the state of step k (stamp k * dt), waits for the
torque command stamped k, applies it and publishes step k + 1 — a whole run is deterministic and as fast as the
graph answers. It starts only when every node named in ``wait_for_nodes`` has matched its subscriptions (so no
step is lost) and a controller publishes commands; it fails (exit 1, with a log line) when no command comes for
``command_timeout_s`` of wall time, or at once when the controller's publisher disappears (it exited, or DDS noticed
that its process died) — a dead controller never hangs the run.

``time_mode: realtime``: a wall-clock timer at 1/dt applies the latest command; a watchdog applies the safe
command (no engine or motor torque, friction brake as the pedal demands) and logs once when commands are older
than ``watchdog_s``.

Both modes end at the end of the cycle (or ``t_end``, or the end of the pedal trace with ``driver: bag``, see
``bag_driver``): the final state is published, a summary logged, exit 0.
Progress lines ``progress t=<sim>/<total> s`` are logged every ``progress_every_s`` of sim time (hev-run reads
them).
"""
from __future__ import annotations

import time

from hev_msgs_py import cdr
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import TorqueCommand
from hev_msgs_py.node_utils import HevNode, run_node

from .loop import PlantLoop

PARAMS = {
    'vehicle_config': ('', "vehicle YAML; '' = config/vehicles/city_bus_18t.yaml"),
    'cycle': ('ccbc', 'cycle name under config/cycles/ or a CSV path'),
    'driver': ('moderate-3', "driver name from config/drivers.yaml, or 'bag' (pedal trace from driver_bag)"),
    'driver_bag': ('', "driver:=bag: the bag whose pedal topic drives the plant (same dt; t_end capped to it)"),
    'drivers_config': ('', "drivers YAML; '' = config/drivers.yaml"),
    'seed': (-1, "-1 = the driver's own seed from the drivers file"),
    'dt': (0.02, 'plant step [s] (50 Hz, as the paper samples its drivers)'),
    'soc0': (0.6, 'initial SoC (paper: SoC_ref = 0.6)'),
    'time_mode': ('lockstep', 'lockstep | realtime'),
    't_end': (-1.0, 'stop after this sim time [s]; < 0 = the whole cycle'),
    'command_timeout_s': (15.0, 'lockstep: wall time without a command before the run fails'),
    'start_timeout_s': (60.0, 'lockstep: wall time to wait for wait_for_nodes to match'),
    'watchdog_s': (0.1, 'realtime: commands older than this -> safe command'),
    'progress_every_s': (60.0, 'sim seconds between progress log lines'),
    'publish_clock': (True, 'publish /clock (sim time) every step'),
}


def _make_driver(name: str, drivers_config: str, seed: int, bag: str):
    if name == 'bag':
        from .bag_driver import BagDriver
        if not bag:
            raise ValueError("plant_sim parameter 'driver_bag': driver:=bag needs a bag path")
        return BagDriver.from_bag(bag, drivers_config=drivers_config or None)
    from .drivers import load_driver
    drv = load_driver(name, drivers_config or None)
    if seed >= 0:
        drv.seed = int(seed)
    return drv


class PlantSimNode(HevNode):
    def __init__(self, **kwargs):
        super().__init__('plant_sim', **kwargs)
        from rcl_interfaces.msg import ParameterDescriptor
        for name, (default, desc) in PARAMS.items():
            # dynamic typing: every value is checked below (an int for a float, -p t_end:=100, is accepted; a bad
            # value gives "plant_sim parameters: key ..., got ..., expected ..." instead of a type error)
            self.declare_parameter(name, default, ParameterDescriptor(description=desc, dynamic_typing=True))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        from hev_powertrain import params as P
        from hev_powertrain.config import load_vehicle
        from .cycle import load_cycle
        N = 'plant_sim'
        for k in ('vehicle_config', 'driver_bag', 'drivers_config'):
            P.string(N, k, g(k), "a path string ('' = the default)")
        cycle = P.string(N, 'cycle', g('cycle'), 'a shipped cycle name or a CSV path')
        drv_name = P.string(N, 'driver', g('driver'), "a driver name of the drivers file, or 'bag'")
        seed = P.integer(N, 'seed', g('seed'), -1, 2 ** 63 - 1, "an integer >= 0, or -1 for the driver's own seed")
        dt = P.number(N, 'dt', g('dt'), 1e-4, 1.0, unit='s')
        t_end = P.number(N, 't_end', g('t_end'), what='a finite number of seconds > 0, or < 0 for the whole cycle')
        if t_end == 0:
            raise P.NodeParamError(N, 't_end', g('t_end'), 'a finite number of seconds > 0, or < 0 for the whole cycle')
        self.time_mode = P.choice(N, 'time_mode', g('time_mode'), ('lockstep', 'realtime'))
        self.command_timeout = P.number(N, 'command_timeout_s', g('command_timeout_s'), 0.0, 86400.0, lo_open=True,
                                        unit='s')
        self.start_timeout = P.number(N, 'start_timeout_s', g('start_timeout_s'), 0.0, 86400.0, lo_open=True,
                                      unit='s')
        self.watchdog = P.number(N, 'watchdog_s', g('watchdog_s'), 0.0, 3600.0, lo_open=True, unit='s')
        self.progress_every_ns = int(P.number(N, 'progress_every_s', g('progress_every_s'), 0.0, 1e6, lo_open=True,
                                              unit='s') * 1e9)
        self.publish_clock = P.boolean(N, 'publish_clock', g('publish_clock'))
        self.vehicle = load_vehicle(g('vehicle_config') or None)
        bat = self.vehicle.battery
        soc0 = P.number(N, 'soc0', g('soc0'), bat.soc_min, bat.soc_max,
                        what=f'a number in the battery operating window [{bat.soc_min:g}, {bat.soc_max:g}] of '
                             f'{self.vehicle.source}')
        self.cycle = load_cycle(cycle)
        driver = _make_driver(drv_name, g('drivers_config'), seed, g('driver_bag'))
        self.loop = PlantLoop(self.vehicle, self.cycle, driver, dt=dt, soc0=soc0, t_end=t_end)
        self._next_progress_ns = self.progress_every_ns

        self.pubs = {t: self.contract_publisher(t) for t in (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN, T.ACCEL,
                                                             T.PLANT_DIAGNOSTICS)}
        self.pub_clock = self.contract_publisher(T.CLOCK) if self.publish_clock else None
        self.msgs = {t: T.spec(t).msg_class()() for t in (*self.pubs, T.CLOCK)}
        # taken serialized and read with hev_msgs_py.cdr: 3 us instead of rclpy's ~20 us, on the lockstep's critical path
        self.cmd_sub = self.contract_subscription(T.TORQUE_CMD, self._on_command, raw=True)
        self._started = False
        self._t_start_wait = time.monotonic()
        self._t_last_publish = None
        self._t_wall0 = None
        self._latest_cmd: TorqueCommand | None = None
        self._latest_cmd_wall = None
        self._safe = False
        if self.time_mode == 'lockstep':
            self.create_timer(0.02, self._lockstep_timer)
        else:
            self.create_timer(self.loop.dt, self._realtime_tick)
        drv = g('driver') if g('driver') != 'bag' else f"bag {g('driver_bag')}"
        self.get_logger().info(f'{self.cycle.name}: {self.loop.n_steps} steps of {self.loop.dt} s, driver '
                               f'{drv}, {self.time_mode}')
        if self.loop.t_end_capped:
            self.get_logger().info(f'driver bag: the recorded pedal trace ends at {driver.max_duration_s:g} s; '
                                   f'the run stops there (t_end {self.loop.t_end:g} s)')

    # ------------------------------------------------------------------ publishing
    def _publish_observation(self):
        obs = self.loop.observe()
        m, p = self.msgs, self.pubs
        w = self._publish_writers()
        # the controller's inputs first (it is on the critical path of lockstep), then the rest
        if w is not None:       # CDR bytes (hev_msgs_py.cdr_write): 35-45 % less CPU than messages (bench_publish)
            p[T.PEDAL].publish(w[T.PEDAL].write(obs.pedal))
            p[T.ODOM].publish(w[T.ODOM].write(obs.motion))
            p[T.BATTERY].publish(w[T.BATTERY].write(obs.battery))
            p[T.POWERTRAIN].publish(w[T.POWERTRAIN].write(obs.powertrain))
            p[T.ACCEL].publish(w[T.ACCEL].write(obs.motion))
            p[T.PLANT_DIAGNOSTICS].publish(w[T.PLANT_DIAGNOSTICS].write(obs.diagnostics))
            if self.pub_clock is not None:
                self.pub_clock.publish(w[T.CLOCK].write(obs.pedal.stamp_ns))
        else:
            p[T.PEDAL].publish(C.fill_pedal(m[T.PEDAL], obs.pedal))
            p[T.ODOM].publish(C.fill_odom(m[T.ODOM], obs.motion))
            p[T.BATTERY].publish(C.fill_battery(m[T.BATTERY], obs.battery))
            p[T.POWERTRAIN].publish(C.fill_powertrain(m[T.POWERTRAIN], obs.powertrain))
            p[T.ACCEL].publish(C.fill_accel(m[T.ACCEL], obs.motion))
            p[T.PLANT_DIAGNOSTICS].publish(C.fill_diagnostics(m[T.PLANT_DIAGNOSTICS], obs.diagnostics))
            if self.pub_clock is not None:
                self.pub_clock.publish(C.clock_msg(obs.pedal.stamp_ns, m[T.CLOCK]))
        self._t_last_publish = time.monotonic()
        stamp = obs.pedal.stamp_ns
        if stamp >= self._next_progress_ns or self.loop.done:
            self._log_progress(stamp)
            self._next_progress_ns += self.progress_every_ns

    def _publish_writers(self):
        """The CDR writers of the published topics (same bytes as the filled messages, test/msgs/test_cdr_write.py),
        made on first use; None = publish message objects (environment HEV_CDR_PUBLISH=0)."""
        try:
            return self._cdr_writers
        except AttributeError:
            from hev_msgs_py import cdr_write
            self._cdr_writers = cdr_write.plant_writers() if cdr_write.enabled() else None
            return self._cdr_writers

    def _log_progress(self, stamp):
        wall = time.monotonic() - (self._t_wall0 or time.monotonic())
        rtf = (stamp / 1e9) / wall if wall > 0 else float('inf')
        self.get_logger().info(f'progress t={stamp / 1e9:.1f}/{self.loop.t_end:.1f} s (real-time factor '
                               f'{rtf:.1f}x, SoC {self.loop.plant.soc:.4f})')

    def _finish_run(self):
        self._publish_observation()        # the final state
        s = self.loop.summary()
        wall = time.monotonic() - self._t_wall0
        self.get_logger().info(f'stepped {self.loop.k} steps in {wall:.3f} s wall '
                               f'({self.loop.k * self.loop.dt / wall:.1f}x real time)')
        self.finish(0, f'cycle done: {s["distance_m"] / 1000:.3f} km (cycle {s["cycle_distance_m"] / 1000:.3f} km),'
                       f' fuel {s["fuel_g"]:.1f} g, SoC {s["soc"]:.4f}, engine starts {s["engine_starts"]}, '
                       f'min gap {s["min_gap_m"]:.2f} m, clipped {s["clip_counts"] or "never"}')

    # ------------------------------------------------------------------ lockstep
    def _lockstep_timer(self):
        if self.exit_code is not None:
            return
        now = time.monotonic()
        if not self._started:
            missing = self.unmatched_outputs()
            if self.cmd_sub.get_publisher_count() < 1:
                missing.append(f'{T.TORQUE_CMD} publisher (a controller)')
            if not missing:
                self._started = True
                self._t_wall0 = now
                self._publish_observation()
            elif now - self._t_start_wait > self.start_timeout:
                self.finish(1, f'start timeout: after {self.start_timeout:.0f} s still waiting for {missing}')
            return
        if self.cmd_sub.get_publisher_count() < 1:
            # the controller exited or its process died and DDS has noticed: no command will ever come
            self.finish(1, f'the controller is gone (no publisher of {T.TORQUE_CMD}) while step {self.loop.k} '
                           f'(t={self.loop.stamp_ns / 1e9:.2f} s) waits for its torque command')
        elif self._t_last_publish is not None and now - self._t_last_publish > self.command_timeout:
            self.finish(1, f'no torque command for step {self.loop.k} (t={self.loop.stamp_ns / 1e9:.2f} s) within '
                           f'{self.command_timeout:g} s (command_timeout_s): is the controller alive?')

    def _on_command(self, msg):
        try:
            cmd = cdr.command(msg)
        except ValueError as exc:           # a command that breaks the contract's layout (ContractError included)
            self.get_logger().error(str(exc), throttle_duration_sec=5.0)
            return
        if self.time_mode == 'realtime':
            self._latest_cmd, self._latest_cmd_wall = cmd, time.monotonic()
            return
        if not self._started or self.exit_code is not None or cmd.stamp_ns != self.loop.stamp_ns:
            return                          # a stale or duplicate answer: lockstep takes only the pending step
        if not self._step(cmd):
            return
        if self.loop.done:
            self._finish_run()
        else:
            self._publish_observation()

    def _step(self, cmd) -> bool:
        try:
            self.loop.apply(cmd)
            return True
        except Exception as exc:  # a physical limit the command broke (e.g. SoC out of its window)
            self.finish(1, f'plant step {self.loop.k} failed: {type(exc).__name__}: {exc}')
            return False

    # ------------------------------------------------------------------ realtime
    def _realtime_tick(self):
        if self.exit_code is not None:
            return
        if self._t_wall0 is None:
            self._t_wall0 = time.monotonic()
            self._publish_observation()
            return
        obs = self.loop.observe()
        now = time.monotonic()
        fresh = self._latest_cmd is not None and now - self._latest_cmd_wall <= self.watchdog
        if fresh:
            c = self._latest_cmd
            cmd = TorqueCommand(obs.pedal.stamp_ns, c.engine_torque, c.motor_torque, c.friction_brake_torque,
                                c.engine_on)
            if self._safe:
                self.get_logger().info('torque commands are back')
            self._safe = False
        else:
            _, brake = self.vehicle.pedal.demand(obs.pedal.throttle, obs.pedal.brake, obs.motion.speed,
                                                 obs.powertrain.gear)
            cmd = TorqueCommand(obs.pedal.stamp_ns, 0.0, 0.0, brake, False)
            if not self._safe and self._latest_cmd is not None:
                self.get_logger().warning(f'no torque command for {self.watchdog:.2f} s: safe command (no engine '
                                          'or motor torque, friction brake as demanded)')
            self._safe = True
        if not self._step(cmd):
            return
        if self.loop.done:
            self._finish_run()
        else:
            self._publish_observation()


def main(args=None):
    raise SystemExit(run_node(PlantSimNode, args))


if __name__ == '__main__':
    main()
