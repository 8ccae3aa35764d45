"""Issue 3: plant_sim in lockstep with a trivial engine-only controller node (written here) over the first 60 s of
the CCBC (30 s standstill, then the first acceleration); the odometry it publishes equals — bit for bit — the
pure-Python PlantLoop driven by the same controller function on the inputs as a node receives them
(Joy/BatteryState float32 rounding: as_received_pedal / as_received_battery). The plant finishes by itself
(exit code 0 via finish) after publishing the final state."""
from __future__ import annotations

import math

import pytest
from rclpy.node import Node

from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import TorqueCommand
from hev_msgs_py.join import StampJoin
from hev_msgs_py.qos import qos_for
from hev_plant_sim.node import PlantSimNode
from hev_powertrain.config import load_vehicle

from integration_helpers import Monitor, overrides, run_plant, stamps, wait_matched

pytestmark = pytest.mark.slow

T_END = 60.0                      # s: 30 s standstill + 30 s of driving (the cycle's first acceleration)
DT_NS = 20_000_000
N_STEPS = int(T_END / 0.02)       # 3000 plant steps, 3001 published states (the last is the final state)
_INPUTS = (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN)
_READ = {T.PEDAL: C.pedal_from_msg, T.ODOM: C.motion_from_msgs, T.BATTERY: C.battery_from_msg,
         T.POWERTRAIN: C.powertrain_from_msg}
V_ON = 0.1                        # m/s: "moving" (the driver's standstill threshold)


def engine_only_command(vehicle, pedal, motion, battery, powertrain) -> TorqueCommand:
    """Engine-only split: T_e = min(demand, T_e,max(n_e)) with n_e = max(n_in, n_idle) (the clutch slips at
    launch), T_m = 0, friction brake = braking demand; engine on while moving or pulling away."""
    del battery                                        # joined like a real controller, not needed here
    t_dem, t_brk = vehicle.pedal.demand(pedal.throttle, pedal.brake, motion.speed, powertrain.gear)
    on = motion.speed > V_ON or pedal.throttle > 0.0
    if not on:
        return TorqueCommand(pedal.stamp_ns, 0.0, 0.0, t_brk, False)
    n_e = max(vehicle.driveline.n_in_rpm(motion.speed, powertrain.gear), vehicle.engine.n_idle_rpm)
    return TorqueCommand(pedal.stamp_ns, min(t_dem, vehicle.engine.t_max_s(n_e)), 0.0, t_brk, True)


class EngineOnlyControllerNode(Node):
    """Answers each complete input set (joined by stamp) with a TorqueCommand of the same stamp."""

    def __init__(self, context, vehicle):
        super().__init__('ecms_controller', context=context)     # the controller's stand-in: its real name
        self.vehicle = vehicle
        self.join = StampJoin(_INPUTS)
        self.pub = self.create_publisher(T.spec(T.TORQUE_CMD).msg_class(), T.TORQUE_CMD, qos_for(T.TORQUE_CMD))
        self.subs = [self.create_subscription(T.spec(t).msg_class(), t, lambda m, t=t: self._on(t, m), qos_for(t))
                     for t in _INPUTS]
        self.sent: list[TorqueCommand] = []

    def _on(self, topic, msg):
        rec = _READ[topic](msg)
        s = self.join.add(topic, rec.stamp_ns, rec)
        if s is None:
            return
        cmd = engine_only_command(self.vehicle, s[T.PEDAL], s[T.ODOM], s[T.BATTERY], s[T.POWERTRAIN])
        self.sent.append(cmd)
        self.pub.publish(C.to_msg(cmd))


def offline_reference(vehicle):
    """PlantLoop + the same controller function in pure Python: (odom records k = 0..N, commands)."""
    from hev_plant_sim.cycle import load_cycle
    from hev_plant_sim.drivers import load_driver
    from hev_plant_sim.loop import PlantLoop
    loop = PlantLoop(vehicle, load_cycle('ccbc'), load_driver('moderate-3'), dt=0.02, soc0=0.6, t_end=T_END)
    motions, cmds = [], []
    while not loop.done:
        o = loop.observe()
        motions.append(o.motion)
        cmd = engine_only_command(vehicle, C.as_received_pedal(o.pedal), o.motion, C.as_received_battery(o.battery),
                                  o.powertrain)
        cmds.append(cmd)
        loop.apply(cmd)
    motions.append(loop.observe().motion)
    return motions, cmds, loop


def test_lockstep_plant_speed_trace_equals_the_offline_loop(ros):
    vehicle = load_vehicle()
    want_motion, want_cmds, ref_loop = offline_reference(vehicle)
    # the reference itself: 3000 steps, standstill for 30 s, then the bus drives off and keeps moving
    assert len(want_motion) == N_STEPS + 1 and ref_loop.k == N_STEPS
    assert all(m.speed == 0.0 for m in want_motion[:1400])                   # 0..28 s
    assert max(m.speed for m in want_motion) > 3.5 and want_motion[-1].distance > 50.0   # lead: 15 km/h at 40 s
    assert any(c.engine_torque > 0 for c in want_cmds) and any(c.friction_brake_torque > 0 for c in want_cmds)

    ctrl = ros.add(EngineOnlyControllerNode(ros.context, vehicle))
    mon = ros.add(Monitor(ros.context, (T.ODOM, T.PEDAL, T.POWERTRAIN, T.TORQUE_CMD)))
    # wait_for_nodes '' (default): the plant starts once a TORQUE_CMD publisher is matched; the test holds it
    # out of the executor until its outputs reach the controller and the monitor, so no step is lost
    plant = PlantSimNode(context=ros.context, parameter_overrides=overrides(t_end=T_END, wait_for_nodes=''))
    wait_matched(ros, [(t, plant.contract_pubs[t], n) for t, n in ((T.PEDAL, 2), (T.ODOM, 2), (T.POWERTRAIN, 2),
                                                          (T.BATTERY, 1))] + [('cmd', ctrl.pub, 2)])
    wall = run_plant(ros, plant, timeout=50.0)
    final = N_STEPS * DT_NS
    # the final state (stamp 60 s) was published before finish(); let it reach the monitor
    ros.spin_until(lambda: mon.got[T.ODOM] and mon.got[T.ODOM][-1].stamp_ns == final, 5.0, 'the final state')
    ros.spin_for(0.2)

    assert plant.exit_code == 0 and plant.loop.done and 'cycle done' in plant.exit_message
    odom = mon.got[T.ODOM]
    assert stamps(odom) == [k * DT_NS for k in range(N_STEPS + 1)]             # every state once, in order
    assert [m.speed for m in odom] == [m.speed for m in want_motion]            # exact, bit for bit
    assert [m.distance for m in odom] == [m.distance for m in want_motion]
    # the controller answered every state once (the final one too: the plant ignores that answer); the commands
    # of the 3000 steps equal the offline ones
    assert stamps(ctrl.sent) == [k * DT_NS for k in range(N_STEPS + 1)]       # it also answers the final state
    assert ctrl.sent[:N_STEPS] == want_cmds
    assert mon.got[T.TORQUE_CMD] == ctrl.sent
    # applied torques of step k (in the state of k + 1) are the commanded ones (engine-only: never clipped here)
    pt = mon.got[T.POWERTRAIN]
    assert [p.engine_torque for p in pt[1:]] == [c.engine_torque if c.engine_on else 0.0 for c in want_cmds]
    assert all(p.motor_torque == 0.0 for p in pt)
    assert math.isfinite(wall)
    print(f'lockstep 60 s CCBC: {wall:.1f} s wall for {N_STEPS} steps')
