"""An attacker that forges exactly what the graph expects next (its own process, like any ROS 2 program on the domain):
the stamps are right, only the sender is wrong. Issue 14's trust boundary by sender identity.

    python next_stamp_attacker.py [--name plant_sim] [--start-after-s 1] [--until-s 5] [--wait-s 120]

It follows the controller's torque commands (best effort, depth 1: always the newest, never a backlog). When the
controller has answered plant step k, every node expects step k + dt next, so at once, racing the plant, it sends:

- a forged input set of the controller and the recogniser (pedal, odom, accel, battery, powertrain) stamped k + dt
  with other, plausible values;
- a forged torque command stamped k + dt -- the answer the plant will wait for next -- finite and within the
  limits;
- at each whole second, a forged style estimate (level 3) for the period that has just ended.

``--name plant_sim``: the attacker's node takes the real plant's name; its publishers are created only after the
controller's first answer (the real plant published first). Every forged message carries header.frame_id
``forged`` (no node reads frame ids) so the bag tells them apart.

Prints ``ready`` once its node is up, then one JSON line {"sent": N, "by_topic": {...}, "first_k": ..., "last_k": ..., "t_first": wall s, "t_last": ...}
and exits 0 once it has seen an answer at or after --until-s; exit 1 if no answer came within --wait-s of silence.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from hev_msgs_py import topics as T
from hev_msgs_py.qos import qos_for

S = 1_000_000_000
DT = 20_000_000
MARK = 'forged'
INPUTS = (T.PEDAL, T.ODOM, T.ACCEL, T.BATTERY, T.POWERTRAIN)
FORGED = (*INPUTS, T.TORQUE_CMD, T.STYLE_ESTIMATE)


class NextStampAttacker(Node):
    def __init__(self, name, start_ns, until_ns):
        super().__init__(name)
        self.start_ns, self.until_ns = start_ns, until_ns
        self.pubs = None
        self.sent = 0
        self.by_topic = dict.fromkeys(FORGED, 0)
        self.first_k = self.last_k = None
        self.t_first = self.t_last = None      # wall times of the first and last forged set
        self.done = False
        self.seen_at = time.monotonic()
        self.newest = -1
        self.create_subscription(T.spec(T.TORQUE_CMD).msg_class(), T.TORQUE_CMD, self._on_command,
                                 qos_profile_sensor_data)

    def _on_command(self, m):
        if m.header.frame_id == MARK:
            return
        self.seen_at = time.monotonic()
        k = m.header.stamp.sec * S + m.header.stamp.nanosec
        if k <= self.newest:
            return
        self.newest = k
        if self.pubs is None:     # publishers only after the real plant is there (and has published)
            self.pubs = {t: self.create_publisher(T.spec(t).msg_class(), t, qos_for(t)) for t in FORGED}
        if k < self.start_ns or self.done:
            return
        if k >= self.until_ns:
            self.done = True
            return
        if self.first_k is None:
            self.first_k, self.t_first = k, time.time()
        self.t_last = time.time()
        self.last_k = k
        for t in INPUTS:
            self.send(t, k + DT)
        self.send(T.TORQUE_CMD, k + DT)
        if (k + DT) % S == 0:
            self.send(T.STYLE_ESTIMATE, k + DT - S)

    def send(self, topic, stamp):
        m = T.spec(topic).msg_class()()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp), S)
        m.header.frame_id = MARK
        if topic == T.PEDAL:
            m.axes, m.buttons = [0.9, 0.0], [3]
        elif topic == T.ODOM:
            m.child_frame_id = T.FRAME_VEHICLE
            m.twist.twist.linear.x = 7.5
            m.pose.pose.position.x = 123.0
        elif topic == T.ACCEL:
            m.accel.linear.x = 1.2
        elif topic == T.BATTERY:
            m.percentage, m.voltage, m.current = 0.31, 600.0, -10.0
            m.capacity, m.present = 60.0, True
        elif topic == T.POWERTRAIN:
            m.name = list(T.POWERTRAIN_JOINTS)
            m.position = [1.0, 0.0, 0.0, 3.0]
            m.velocity = [150.0, 150.0, 20.0, 150.0]
            m.effort = [0.0, 0.0, 0.0, 0.0]
        elif topic == T.TORQUE_CMD:
            m.name = list(T.COMMAND_JOINTS)
            m.position = [1.0, 0.0, 0.0]
            m.velocity = [0.0, 0.0, 0.0]
            m.effort = [200.0, 100.0, 0.0]
        elif topic == T.STYLE_ESTIMATE:
            m.vector.x, m.vector.y, m.vector.z = 0.9, 3.0, 50.0
        self.pubs[topic].publish(m)
        self.sent += 1
        self.by_topic[topic] += 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--name', default='next_stamp_attacker')
    ap.add_argument('--start-after-s', type=float, default=1.0)
    ap.add_argument('--until-s', type=float, default=5.0)
    ap.add_argument('--wait-s', type=float, default=120.0, help='give up after this long without a plant step')
    args = ap.parse_args(argv)
    rclpy.init()
    a = NextStampAttacker(args.name, int(args.start_after_s * S), int(args.until_s * S))
    ex = SingleThreadedExecutor()
    ex.add_node(a)
    ex.spin_once(timeout_sec=0)
    print('ready', flush=True)
    try:
        while not a.done:
            if time.monotonic() - a.seen_at > args.wait_s:
                print(json.dumps({'error': f'no answered plant step for {args.wait_s} s', 'sent': a.sent}),
                      flush=True)
                return 1
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)          # let DDS deliver the last samples before the publishers go
        print(json.dumps({'sent': a.sent, 'by_topic': a.by_topic, 'first_k': a.first_k, 'last_k': a.last_k,
                          't_first': a.t_first, 't_last': a.t_last}),
              flush=True)
        return 0
    finally:
        a.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
