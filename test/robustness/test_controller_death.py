"""Issue 9, faults: the controller dies (SIGKILL) under a running plant.

Lockstep: the plant must not wait forever — it ends the run with exit 1 and a message naming the missing command
(at once when DDS reports the controller's publisher gone, else after ``command_timeout_s``).
Realtime: the plant keeps running and applies its safe command (no engine or motor torque), logged once.
The controller runs as its own process (its console script, as ``ros2 run`` starts it) so it can really be killed.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import QoSProfile, ReliabilityPolicy

from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.qos import qos_for
from hev_plant_sim.node import PlantSimNode
from hev_powertrain.paths import config_path

from integration_helpers import overrides

BIN = Path(sys.executable).parent
COMMAND_TIMEOUT_S = 3.0
STEP_NS = 20_000_000
#: realtime: the steps after the kill that may still carry the last command (the watchdog period and the commands
#: in flight at the kill): 50 steps = 1 s of sim time, ten times the 0.1 s watchdog
SETTLE_STEPS = 50


def _start_controller(ros, tmp_path, **params) -> tuple[subprocess.Popen, Path]:
    args = [str(BIN / 'ecms_controller'), '--ros-args', '--params-file', str(config_path('ecms_controller.yaml'))]
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    log = tmp_path / 'ecms_controller.log'
    proc = subprocess.Popen(args, env=dict(ros.env, PYTHONUNBUFFERED='1'), stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, start_new_session=True)
    return proc, log


def _kill(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10.0)


def _rosout(ros, name):
    got = []
    node = ros.node('death_rosout')
    node.create_subscription(Log, '/rosout', lambda m: got.append(m.msg) if m.name == name else None,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    return got


def test_lockstep_plant_fails_cleanly_when_the_controller_is_killed(ros, tmp_path):
    proc, log = _start_controller(ros, tmp_path, strategy='ecms')
    try:
        plant = ros.add(PlantSimNode(context=ros.context, parameter_overrides=overrides(
            t_end=600.0, wait_for_nodes='ecms_controller', command_timeout_s=COMMAND_TIMEOUT_S,
            start_timeout_s=40.0)))
        ros.spin_until(lambda: plant.loop.k >= 200 or plant.exit_code is not None, 60.0,
                       f'200 lockstep steps (controller log: {log.read_text()[-2000:]})')
        assert plant.exit_code is None, plant.exit_message
        _kill(proc)
        t_kill = time.monotonic()
        k_kill = plant.loop.k
        # bounded: the command timeout plus margin for a loaded machine, never the 600 s cycle
        ros.spin_until(lambda: plant.exit_code is not None, COMMAND_TIMEOUT_S + 20.0, 'the plant to give up')
        waited = time.monotonic() - t_kill
    finally:
        _kill(proc)
    assert plant.exit_code == 1
    msg = plant.exit_message
    assert f'step {plant.loop.k}' in msg and ('no torque command' in msg or 'controller is gone' in msg), msg
    assert plant.loop.k <= k_kill + 1                  # no step without a command
    print(f'plant gave up {waited:.2f} s after the kill: {msg}')


@pytest.mark.slow
def test_realtime_plant_applies_the_safe_command_when_the_controller_is_killed(ros, tmp_path):
    proc, log = _start_controller(ros, tmp_path, strategy='ecms', time_mode='realtime')
    logs = _rosout(ros, 'plant_sim')
    states = []
    mon = ros.node('death_monitor')
    mon.create_subscription(T.spec(T.POWERTRAIN).msg_class(), T.POWERTRAIN,
                            lambda m: states.append(C.powertrain_from_msg(m)), qos_for(T.POWERTRAIN))
    try:
        # the CCBC from 40 s: the bus drives (the first 30 s are standstill, where every command is near zero)
        plant = ros.add(PlantSimNode(context=ros.context, parameter_overrides=overrides(
            time_mode='realtime', t_end=120.0, watchdog_s=0.1)))
        ros.spin_until(lambda: plant.cmd_sub.get_publisher_count() >= 1, 40.0,
                       f'the controller (log: {log.read_text()[-2000:]})')
        ros.spin_until(lambda: any(s.engine_torque > 1.0 or abs(s.motor_torque) > 1.0 for s in states), 90.0,
                       'commands with torque')
        _kill(proc)
        n_logs = len(logs)
        # by stamps, not receipt times (issue 14 case 10): the states of the steps from 1 s of sim time after the
        # step pending at the kill on (the watchdog is 0.1 s; a realtime step is 0.02 s of wall time or more, so
        # 50 steps are more than the watchdog on any machine), 50 of them (the plant keeps running)
        late_from = plant.loop.stamp_ns + SETTLE_STEPS * STEP_NS

        def late():
            return [s for s in states if s.stamp_ns > late_from]
        ros.spin_until(lambda: len(late()) >= 50 or plant.exit_code is not None, 120.0,
                       '50 plant steps after the kill')
        assert plant.exit_code is None, plant.exit_message     # realtime keeps going
    finally:
        _kill(proc)
        ros.spin_for(0.3)
    assert len(late()) >= 50
    assert all(s.engine_torque == 0.0 and s.motor_torque == 0.0 for s in late()), late()[:5]
    # logged once: the plant goes to its safe command after the kill (or already was on it: a controller starved of
    # CPU on a loaded machine goes stale before, its own safe commands carry no step stamp and the plant refuses
    # them, issue 14) and never comes back from it
    ros.spin_for(0.3)
    after = [m for m in logs[n_logs:] if 'safe command' in m or 'are back' in m]
    transitions = [m for m in logs if 'safe command' in m or 'are back' in m]
    assert transitions and 'safe command' in transitions[-1], logs
    assert len(after) <= 1 and not any('are back' in m for m in after), after
