"""Issue 9, faults: the style recogniser stops or dies mid-run.

The controller (aecms_style, lockstep and realtime) is fed valid inputs by the test; a scripted stand-in for the
recogniser publishes level +3 for the first periods, then falls silent (or its node is destroyed: the publisher
disappears), then comes back. Expected: within ``style_timeout_s`` the controller degrades to constant-EF ECMS
(level 0, EF = s0 of Eq. 30), logs it once (on /rosout), answers every step meanwhile, and resumes the style
adaptation (EF = s0 + lambda * S) as soon as estimates return.
"""
from __future__ import annotations

import time

import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import QoSProfile, ReliabilityPolicy

from hev_ecms_controller.node import EcmsControllerNode
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import BatterySample, PedalSample, PowertrainSample, StyleEstimate, VehicleMotion
from hev_msgs_py.qos import qos_for

from integration_helpers import overrides

S = 1_000_000_000
DT_NS = 20_000_000
LAMBDA = 0.15
S0 = 2.5


class Rig:
    """The controller plus a test node that plays plant and recogniser and listens to EF and /rosout."""

    def __init__(self, ros, time_mode: str, timeout_s: float):
        self.ros = ros
        self.ctrl = ros.add(EcmsControllerNode(context=ros.context, parameter_overrides=overrides(
            strategy='aecms_style', lambda_style=LAMBDA, s0=S0, time_mode=time_mode, style_timeout_s=timeout_s,
            input_max_age_s=60.0)))
        self.node = ros.node('plant_sim')           # the plant's stand-in (its real node name: a trusted input)
        self.pubs = {t: self.node.create_publisher(T.spec(t).msg_class(), t, qos_for(t))
                     for t in (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN)}
        self.style = ros.node('style_recognizer')           # the recogniser's stand-in (its real node name)
        self.pub_est = self.style.create_publisher(T.spec(T.STYLE_ESTIMATE).msg_class(), T.STYLE_ESTIMATE,
                                                   qos_for(T.STYLE_ESTIMATE))
        self.ef: list[float] = []
        self.cmds = []
        self.node.create_subscription(T.spec(T.EQUIVALENCE_FACTOR).msg_class(), T.EQUIVALENCE_FACTOR,
                                      lambda m: self.ef.append(m.data), qos_for(T.EQUIVALENCE_FACTOR))
        self.node.create_subscription(T.spec(T.TORQUE_CMD).msg_class(), T.TORQUE_CMD,
                                      lambda m: self.cmds.append(C.command_from_msg(m)), qos_for(T.TORQUE_CMD))
        self.logs: list[Log] = []
        self.node.create_subscription(Log, '/rosout', lambda m: self.logs.append(m) if m.name == 'ecms_controller'
                                      else None, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                       and self.pub_est.get_subscription_count() >= 1
                       and self.ctrl.contract_pubs[T.TORQUE_CMD].get_subscription_count() >= 1
                       and self.ctrl.contract_pubs[T.EQUIVALENCE_FACTOR].get_subscription_count() >= 1, 20.0, 'discovery')
        self.k = 0

    def step(self, timeout=20.0):
        """Publish the inputs of step k (a bus cruising at 8 m/s, light throttle) and wait for its answer."""
        stamp = self.k * DT_NS
        self.pubs[T.PEDAL].publish(C.fill_pedal(T.spec(T.PEDAL).msg_class()(), PedalSample(stamp, 0.3, 0.0)))
        self.pubs[T.ODOM].publish(C.fill_odom(T.spec(T.ODOM).msg_class()(),
                                               VehicleMotion(stamp, 8.0, 0.0, 8.0 * stamp / S)))
        self.pubs[T.BATTERY].publish(C.fill_battery(T.spec(T.BATTERY).msg_class()(),
                                                     BatterySample(stamp, 0.6, 640.0, 0.0, 60.0)))
        self.pubs[T.POWERTRAIN].publish(C.fill_powertrain(T.spec(T.POWERTRAIN).msg_class()(), PowertrainSample(
            stamp, 3, True, 120.0, 200.0, 120.0, 0.0, 20.0, 0.0)))
        n = len(self.cmds) + 1
        self.ros.spin_until(lambda: len(self.cmds) >= n and len(self.ef) >= n, timeout, f'the answer to step {self.k}')
        assert self.cmds[-1].stamp_ns == stamp
        self.k += 1
        return self.ef[-1]

    def estimate(self, period: int, level: int):
        self.pub_est.publish(C.fill_style_estimate(T.spec(T.STYLE_ESTIMATE).msg_class()(),
                                                   StyleEstimate(period * S, level, 0.5, 50)))

    def warnings(self, text):
        return [m.msg for m in self.logs if text in m.msg]


def _ef(level):
    return S0 + LAMBDA * level          # Eq. 30


def test_lockstep_silent_recogniser_degrades_once_and_resumes(ros):
    rig = Rig(ros, 'lockstep', timeout_s=0.5)
    efs = {}
    for period in range(1, 9):
        # the 50 steps of the period that ends at `period` s; before the first step at or after boundary p s, the
        # estimate of period p: published for periods 1-3 and 7-8, missing for 4-6 (the recogniser is silent)
        for _ in range(50):
            if rig.k % 50 == 0 and rig.k > 0:
                p = rig.k // 50                   # boundary p s: the estimate of period p is due before this step
                if p in (1, 2, 3, 7, 8):
                    rig.estimate(p, 3)
                if p == 7:      # degraded: no wait at the boundary, the level applies once it has arrived
                    ros.spin_until(lambda: not rig.ctrl.sync.style_degraded, 5.0, 'the estimate of period 7')
            k, t0 = rig.k, time.monotonic()
            efs[k] = (rig.step(), time.monotonic() - t0)
    ef = {k: v[0] for k, v in efs.items()}
    # level 0 until the first period ends, then +3 (EF s0 + 3 lambda) for the steps of periods 2-4
    assert ef[0] == pytest.approx(_ef(0)) and ef[49] == pytest.approx(_ef(0))
    assert all(ef[k] == pytest.approx(_ef(3)) for k in range(50, 200))
    # boundary 4 s: no estimate -> the controller waited style_timeout_s, then constant EF (level 0)
    assert efs[200][1] >= 0.45
    assert all(ef[k] == pytest.approx(_ef(0)) for k in range(200, 350))
    # degraded: boundaries 5 s and 6 s are not waited for
    assert efs[250][1] < 0.45 and efs[300][1] < 0.45
    # the estimate of period 7 arrives: adaptation resumes from boundary 7 s
    assert all(ef[k] == pytest.approx(_ef(3)) for k in range(350, 400)), [ef[k] for k in range(345, 400)]
    assert rig.ctrl.sync.degradations == 1 and not rig.ctrl.sync.style_degraded and rig.ctrl.answered == 400
    ros.spin_for(0.3)
    assert len(rig.warnings('degrading to constant-EF ECMS')) == 1, [m.msg for m in rig.logs]
    assert len(rig.warnings('style adaptation resumed')) == 1


def test_lockstep_recogniser_gone_degrades_without_waiting(ros):
    rig = Rig(ros, 'lockstep', timeout_s=30.0)       # a dead recogniser must not cost the 30 s deadline
    for _ in range(50):
        rig.step()
    rig.estimate(1, -2)
    assert rig.step() == pytest.approx(_ef(-2))
    for _ in range(49):
        rig.step()
    # the recogniser dies: its node (and publisher) disappears
    ros.executor.remove_node(rig.style)
    rig.style.destroy_node()
    ros.nodes.remove(rig.style)
    ros.spin_until(lambda: rig.ctrl.count_publishers(T.STYLE_ESTIMATE) == 0, 10.0, 'the publisher to vanish')
    efs = [rig.step() for _ in range(100)]
    assert rig.ctrl.sync.style_timeouts == 0           # not one 30 s wait ran out: it saw the publisher gone
    assert all(e == pytest.approx(_ef(0)) for e in efs)
    assert rig.ctrl.sync.style_degraded and rig.ctrl.sync.degradations == 1
    ros.spin_for(0.3)
    msgs = rig.warnings('degrading to constant-EF ECMS')
    assert len(msgs) == 1 and 'gone' in msgs[0]


def test_realtime_silent_recogniser_degrades_and_resumes(ros):
    rig = Rig(ros, 'realtime', timeout_s=0.3)
    rig.estimate(1, 2)
    ros.spin_until(lambda: rig.ctrl.core.level == 2, 5.0, 'level 2 applied')
    assert rig.step() == pytest.approx(_ef(2))
    # silent for more than period (1 s) + 0.3 s: the watchdog (20 Hz timer) degrades
    ros.spin_until(lambda: rig.ctrl.sync.style_degraded, 5.0, 'degradation')
    assert rig.step() == pytest.approx(_ef(0))
    rig.estimate(3, -1)
    ros.spin_until(lambda: not rig.ctrl.sync.style_degraded, 5.0, 'resumption')
    assert rig.step() == pytest.approx(_ef(-1))
    ros.spin_for(0.3)
    assert len(rig.warnings('degrading to constant-EF ECMS')) == 1
    assert len(rig.warnings('style adaptation resumed')) == 1
