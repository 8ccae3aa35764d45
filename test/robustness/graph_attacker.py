"""An attacker on the domain of a running graph (its own process, like any ROS 2 program on the network): it follows
the plant's /clock and sends forged, replayed, future-stamped, off-grid and malformed messages on every input topic
of the graph (the controller's and recogniser's inputs, the style estimate and the plant's torque command).

    python graph_attacker.py --case2 [--wait-s 120]
    python graph_attacker.py --count 10000 [--rate 2000] [--wait-s 120]

``--case2`` is issue 14's case 2 as reported: four messages (pedal, odom, battery, powertrain) stamped 1 s ahead of
the current step, then a 1 s flood of future-stamped pedal messages. ``--count N`` sends N messages in rounds that
mix every kind of attack on every input topic (see ``round_plan``), at most ``--rate`` messages per second.

Never a message for the current or the next step itself: those are indistinguishable from the plant's own by their
stamps (only the sender's identity could tell them apart). Every message carries header.frame_id ``forged`` (no
node reads frame ids), so a benchmark can tell them from the graph's own in a bag.

Prints one JSON line {"sent": N, "by_topic": {...}, "by_kind": {...}, "t_first": wall s, "t_last": wall s,
"clock_first_ns": ..., "clock_last_ns": ...} and exits 0; exit 1 if no /clock came within --wait-s.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from hev_msgs_py import topics as T
from hev_msgs_py.qos import qos_for

S = 1_000_000_000
DT = 20_000_000                      # the plant's step (50 Hz)
MARK = 'forged'
INPUTS = (T.PEDAL, T.ODOM, T.ACCEL, T.BATTERY, T.POWERTRAIN, T.STYLE_ESTIMATE, T.TORQUE_CMD)


class Attacker(Node):
    def __init__(self):
        super().__init__('graph_attacker')
        self.pubs = {t: self.create_publisher(T.spec(t).msg_class(), t, qos_for(t)) for t in INPUTS}
        self.clock_ns = None
        from rosgraph_msgs.msg import Clock
        self.create_subscription(Clock, T.CLOCK, self._on_clock, qos_profile_sensor_data)
        self.sent = 0
        self.by_topic = dict.fromkeys(INPUTS, 0)
        self.by_kind: dict[str, int] = {}

    def _on_clock(self, m):
        self.clock_ns = m.clock.sec * S + m.clock.nanosec

    def send(self, kind, topic, stamp, **v):
        m = T.spec(topic).msg_class()()
        stamp = int(stamp)
        sec, nsec = divmod(stamp, S)
        sec = max(-2 ** 31, min(2 ** 31 - 1, sec))
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.header.frame_id = MARK
        if topic == T.PEDAL:
            m.axes = v.get('axes', [v.get('throttle', 0.9), v.get('brake', 0.0)])
            m.buttons = [3]
        elif topic == T.ODOM:
            m.child_frame_id = T.FRAME_VEHICLE
            m.twist.twist.linear.x = float(v.get('speed', 30.0))
            m.pose.pose.position.x = float(v.get('x', 1e6))
        elif topic == T.ACCEL:
            m.accel.linear.x = float(v.get('accel', 5.0))
        elif topic == T.BATTERY:
            m.percentage, m.voltage, m.current = float(v.get('soc', 0.31)), 600.0, -10.0
            m.capacity, m.present = 60.0, True
        elif topic == T.POWERTRAIN:
            m.name = v.get('names', list(T.POWERTRAIN_JOINTS))
            m.position = [1.0, 0.0, 0.0, float(v.get('gear', 6))]
            m.velocity = [150.0, 150.0, 20.0, 150.0]
            m.effort = [0.0, 0.0, 0.0, 0.0]
        elif topic == T.STYLE_ESTIMATE:
            m.vector.x, m.vector.y, m.vector.z = 0.5, float(v.get('level', 3.0)), 50.0
        elif topic == T.TORQUE_CMD:
            m.name = list(T.COMMAND_JOINTS)
            m.position = [1.0, 0.0, 0.0]
            m.velocity = [0.0, 0.0, 0.0]
            m.effort = [float(v.get('te', 1e9)), float(v.get('tm', -1e9)), float(v.get('tb', 0.0))]
        self.pubs[topic].publish(m)
        self.sent += 1
        self.by_topic[topic] += 1
        self.by_kind[kind] = self.by_kind.get(kind, 0) + 1


#: case 2's flood sends at least this many messages (however long a loaded machine takes for them) and for at least
#: 1 s: a count the test can require whatever the attacker's share of the CPU (4 CPU hogs beside the suite left it
#: fewer than 100 in 1 s once)
FLOOD_MIN = 200


def case2(a: Attacker, c: int, flood_s: float = 1.0, flood_min: int = FLOOD_MIN):
    """Issue 14 case 2: a forged input set 1 s ahead, then a flood (>= ``flood_s`` and >= ``flood_min`` messages)
    of future-stamped pedal messages."""
    for t in (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN):
        a.send('forged set 1 s ahead', t, c + S)
    t_end = time.monotonic() + flood_s
    i = 0
    while time.monotonic() < t_end or i < flood_min:
        base = a.clock_ns if a.clock_ns is not None else c
        a.send('future pedal flood', T.PEDAL, base // DT * DT + (2 + i % 400) * DT)
        i += 1
        if i % 50 == 0:
            rclpy.spin_once(a, timeout_sec=0)


def round_plan(c: int) -> list:
    """One round of attacks relative to the plant's current step ``c`` (as last seen on /clock): (kind, topic,
    stamp, values). Every input topic, every kind; future grid stamps at least 1 s ahead of ``c`` (a lockstep plant runs
    ~15x real time: the attacker's view of the current step lags it by a few steps), never the current step."""
    k = c // DT * DT
    sensor = (T.PEDAL, T.ODOM, T.ACCEL, T.BATTERY, T.POWERTRAIN)
    plan = [('forged set 1 s ahead', t, k + S, {}) for t in sensor]
    plan += [('future flood', T.PEDAL, k + S + (1 + i) * DT, {}) for i in range(8)]
    plan += [('future flood', T.ODOM, k + 2 * S + i * DT, {}) for i in range(4)]
    plan += [('replayed set', t, k - 5 * DT, {}) for t in sensor]
    plan += [('off-grid', T.BATTERY, k + 2 * DT + 1, {}), ('off-grid', T.ACCEL, k + 7, {}),
             ('off-grid', T.POWERTRAIN, k + S // 3, {})]
    plan += [('far future', T.POWERTRAIN, 10 ** 18, {}), ('far future', T.ACCEL, 2 ** 60, {}),
             ('far future', T.PEDAL, (2 ** 31 - 1) * S, {})]
    plan += [('non-finite', T.BATTERY, k + 3 * S // 2, {'soc': math.nan}),
             ('non-finite', T.ODOM, k + 3 * S // 2 + DT, {'speed': math.inf})]
    plan += [('malformed', T.PEDAL, k + 3 * S // 2, {'axes': [0.5]}),
             ('malformed', T.POWERTRAIN, k + 3 * S // 2, {'names': ['a', 'b', 'c', 'd']})]
    plan += [('bad estimate', T.STYLE_ESTIMATE, (k // S + 1) * S, {'level': 7.0}),
             ('bad estimate', T.STYLE_ESTIMATE, (k // S + 1) * S, {'level': math.nan}),
             ('bad estimate', T.STYLE_ESTIMATE, 10 ** 18, {'level': 3.0})]
    plan += [('command ahead', T.TORQUE_CMD, k + S, {}), ('command ahead', T.TORQUE_CMD, k + 10 * S, {}),
             ('command replayed', T.TORQUE_CMD, k - 2 * S, {}), ('command far future', T.TORQUE_CMD, 10 ** 18, {}),
             ('command non-finite', T.TORQUE_CMD, k - 3 * S, {'te': math.nan, 'tm': math.inf}),
             ('command off-grid', T.TORQUE_CMD, k + 3, {})]
    return plan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--case2', action='store_true')
    ap.add_argument('--count', type=int, default=0)
    ap.add_argument('--rate', type=float, default=2000.0, help='messages per second at most (--count)')
    ap.add_argument('--start-after-s', type=float, default=2.0, help='sim time to wait for before attacking')
    ap.add_argument('--wait-s', type=float, default=120.0)
    args = ap.parse_args(argv)
    rclpy.init()
    a = Attacker()
    print('ready', flush=True)              # the node is up: a test may start the graph now (wait_ready)
    try:
        deadline = time.monotonic() + args.wait_s
        while a.clock_ns is None or a.clock_ns < args.start_after_s * S:
            if time.monotonic() > deadline:
                print(json.dumps({'error': f'no /clock beyond {args.start_after_s} s within {args.wait_s} s'}))
                return 1
            rclpy.spin_once(a, timeout_sec=0.05)
        t_first, c_first = time.time(), a.clock_ns
        if args.case2:
            case2(a, a.clock_ns)
        while a.sent < args.count:
            rclpy.spin_once(a, timeout_sec=0)
            t0 = time.monotonic()
            plan = round_plan(a.clock_ns)
            for kind, topic, stamp, v in plan:
                a.send(kind, topic, stamp, **v)
            # pace: at most --rate messages per second (the graph keeps running meanwhile)
            time.sleep(max(0.0, len(plan) / args.rate - (time.monotonic() - t0)))
        t_last, c_last = time.time(), a.clock_ns
        time.sleep(0.5)               # let DDS deliver the last samples before the publishers go
        print(json.dumps({'sent': a.sent, 'by_topic': a.by_topic, 'by_kind': a.by_kind, 't_first': t_first,
                          't_last': t_last, 'clock_first_ns': c_first, 'clock_last_ns': c_last}), flush=True)
        return 0
    finally:
        a.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
