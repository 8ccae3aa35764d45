"""HevNode.trusted_input in one process: the controller acts only on its wired publisher's inputs (the plant's,
told by the sender's GID), even when another node sends exactly the step it expects next first."""
from __future__ import annotations

from rclpy.parameter import Parameter

from hev_ecms_controller.node import EcmsControllerNode
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import BatterySample, PedalSample, PowertrainSample, VehicleMotion
from hev_msgs_py.qos import qos_for

S = 1_000_000_000
DT_NS = 20_000_000
INPUTS = (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN)


def _publish_step(pubs, stamp, throttle):
    pubs[T.PEDAL].publish(C.fill_pedal(T.spec(T.PEDAL).msg_class()(), PedalSample(stamp, throttle, 0.0)))
    pubs[T.ODOM].publish(C.fill_odom(T.spec(T.ODOM).msg_class()(), VehicleMotion(stamp, 8.0, 0.0, 8.0 * stamp / S)))
    pubs[T.BATTERY].publish(C.fill_battery(T.spec(T.BATTERY).msg_class()(), BatterySample(stamp, 0.6, 640.0, 0.0,
                                                                                            60.0)))
    pubs[T.POWERTRAIN].publish(C.fill_powertrain(T.spec(T.POWERTRAIN).msg_class()(), PowertrainSample(
        stamp, 3, True, 120.0, 200.0, 120.0, 0.0, 20.0, 0.0)))


def test_the_controller_acts_only_on_the_plants_inputs(ros):
    ctrl = ros.add(EcmsControllerNode(context=ros.context, parameter_overrides=[
        Parameter('strategy', value='ecms'), Parameter('time_mode', value='lockstep')]))
    plant = ros.node('plant_sim')                 # the plant's stand-in: its real node name
    intruder = ros.node('intruder')
    pubs = {n: {t: n.create_publisher(T.spec(t).msg_class(), t, qos_for(t)) for t in INPUTS} for n in (plant, intruder)}
    cmds = []
    plant.create_subscription(T.spec(T.TORQUE_CMD).msg_class(), T.TORQUE_CMD,
                              lambda m: cmds.append(C.command_from_msg(m)), qos_for(T.TORQUE_CMD))
    taken = []
    step = ctrl.core.step

    def recording_step(thr, brk, v, gear, soc):
        taken.append(thr)
        return step(thr, brk, v, gear, soc)
    ctrl.core.step = recording_step
    ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for d in pubs.values() for p in d.values())
                   and ctrl.contract_pubs[T.TORQUE_CMD].get_subscription_count() >= 1, 20.0, 'discovery')
    for k in range(20):
        # the intruder sends exactly the step expected next, first: refused (4 messages per step)
        _publish_step(pubs[intruder], k * DT_NS, 0.9)
        ros.spin_until(lambda: ctrl.gate.rejected['unexpected sender'] >= 4 * (k + 1), 20.0,
                       f'the intruder\'s step {k} refused', progress=lambda: ctrl.gate.rejected['unexpected sender'])
        _publish_step(pubs[plant], k * DT_NS, 0.25)
        ros.spin_until(lambda: len(cmds) >= k + 1, 20.0, f'the answer to step {k}', progress=lambda: len(cmds))
    assert [c.stamp_ns for c in cmds] == [k * DT_NS for k in range(20)]
    assert taken == [C.quantize_pedal(0.25)] * 20               # never the intruder's throttle
    assert ctrl.gate.rejected['unexpected sender'] == 80 and ctrl.gate.held == 0
    assert ctrl.rejections.counts['unexpected sender'] == 80
    assert ctrl.join.dropped == 0                                # nothing of the intruder reached the join
