"""Issue 14, case 2 (the plant's side): the plant takes a torque command only for the step it expects — lockstep,
the pending step, or the next one (kept in one slot: a controller may answer a step before the plant has
published it); realtime, a step it published at most 1 s ago and not older than the last command it took.
Future-stamped, replayed, off-grid and non-finite commands are refused and counted; the run goes on."""
from __future__ import annotations

import math

from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import TorqueCommand
from hev_msgs_py.qos import qos_for
from hev_plant_sim.node import PlantSimNode

from integration_helpers import overrides

S = 1_000_000_000
DT = 20_000_000


def _rig(ros, **params):
    plant = ros.add(PlantSimNode(context=ros.context, parameter_overrides=overrides(t_end=30.0, **params)))
    node = ros.node('ecms_controller')          # the controller's stand-in
    pub = node.create_publisher(T.spec(T.TORQUE_CMD).msg_class(), T.TORQUE_CMD, qos_for(T.TORQUE_CMD))
    msg = T.spec(T.TORQUE_CMD).msg_class()()

    def send(stamp, te=0.0, tm=0.0, tb=0.0):
        pub.publish(C.fill_command(msg, TorqueCommand(int(stamp), te, tm, tb, False)))
    ros.spin_until(lambda: pub.get_subscription_count() >= 1 and plant.cmd_sub.get_publisher_count() >= 1, 20.0,
                   'discovery')
    return plant, send


def test_lockstep_plant_takes_only_the_pending_or_the_next_step(ros):
    plant, send = _rig(ros)
    ros.spin_until(lambda: plant._started, 20.0, 'the plant to start')
    for _ in range(5):
        k = plant.loop.k
        send(plant.loop.stamp_ns)
        ros.spin_until(lambda: plant.loop.k == k + 1, 20.0, f'step {k}')
    k, now = plant.loop.k, plant.loop.stamp_ns
    bad = [now + S, now + 2 * DT, now - DT, now - 10 * S, 10 ** 18, now + 1, -S]
    for st in bad:
        send(st, te=100.0)
    send(now, te=math.nan)                         # the pending step, but not a command anyone may apply
    ros.spin_until(lambda: plant.rejections.counts.get('command stamp', 0) >= len(bad)
                   and plant.rejections.counts.get('non-finite command', 0) >= 1, 20.0, 'the refusals',
                   progress=lambda: plant.rejections.total)
    assert plant.loop.k == k and plant.exit_code is None        # nothing moved the plant
    send(now + DT, te=50.0)                         # the next step's answer first: kept
    ros.spin_for(0.2)
    assert plant.loop.k == k
    send(now)                                      # the pending one: both steps are taken, in order
    ros.spin_until(lambda: plant.loop.k == k + 2, 20.0, 'the pending and the kept step')
    assert plant.rejections.counts == {'command stamp': len(bad), 'non-finite command': 1}, plant.rejections.counts


def test_realtime_plant_refuses_future_replayed_and_old_commands(ros):
    plant, send = _rig(ros, time_mode='realtime', watchdog_s=5.0)
    ros.spin_until(lambda: plant.loop.k >= 60, 60.0, 'the realtime plant to run 60 steps',
                   progress=lambda: plant.loop.k)
    now = plant.loop.stamp_ns
    send(now - 10 * DT, te=10.0)                   # the answer to a step 0.2 s ago: taken
    ros.spin_until(lambda: plant._latest_cmd is not None, 20.0, 'the command taken')
    assert plant._latest_cmd.engine_torque == 10.0
    for st in (now - 20 * DT, plant.loop.stamp_ns + 50 * DT, 10 ** 18, now - 2 * S):   # replayed, future, old
        send(st, te=99.0)
    send(now - 5 * DT, te=math.inf)
    ros.spin_until(lambda: plant.rejections.total >= 5, 20.0, 'the refusals', progress=lambda: plant.rejections.total)
    assert plant._latest_cmd.engine_torque == 10.0 and plant._cmd_floor_ns == now - 10 * DT
    assert plant.rejections.counts == {'command stamp': 4, 'non-finite command': 1}, plant.rejections.counts
