"""Bare two-process rclpy round trip with the contract's QoS (state profile) and the nodes' executor.

    rt_echo.py            echo: answer every JointState on /hev_bench/ping with one on /hev_bench/pong
    rt_echo.py --ping N   publish N pings, each after the previous pong; print the median round trip in us
Used by run_all.py as the denominator of the graph-overhead ratio.
"""
import statistics
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from hev_msgs_py.qos import PROFILES
from hev_msgs_py.topics import QOS_STATE


def main():
    ping = '--ping' in sys.argv
    n = int(sys.argv[sys.argv.index('--ping') + 1]) if ping else 0
    rclpy.init()
    node = rclpy.create_node('rt_ping' if ping else 'rt_echo')
    qos = PROFILES[QOS_STATE]
    ex = EventsExecutor()
    ex.add_node(node)
    if not ping:
        pub = node.create_publisher(JointState, '/hev_bench/pong', qos)
        node.create_subscription(JointState, '/hev_bench/ping', pub.publish, qos)
        try:
            while rclpy.ok():
                ex.spin_once(timeout_sec=0.1)
        except Exception:
            pass
        return 0
    got = [0]
    pub = node.create_publisher(JointState, '/hev_bench/ping', qos)
    sub = node.create_subscription(JointState, '/hev_bench/pong', lambda m: got.__setitem__(0, got[0] + 1), qos)
    deadline = time.monotonic() + 60
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    msg = JointState(name=['engine', 'motor', 'friction_brake'], position=[1.0, 0.0, 0.0], effort=[1.0, 2.0, 3.0])
    # discovery is per endpoint: our reader can have matched the echo's writer before that writer has matched our
    # reader, and a pong sent then is lost (volatile). Ping until the first pong comes back, then count from there.
    while got[0] == 0 and time.monotonic() < deadline:
        pub.publish(msg)
        t_wait = time.monotonic() + 0.2
        while got[0] == 0 and time.monotonic() < t_wait:
            ex.spin_once(timeout_sec=0.05)
    ex.spin_once(timeout_sec=0.2)                # late pongs of those pings
    base = got[0]
    times = []
    for k in range(n + 200):
        t0 = time.perf_counter()
        pub.publish(msg)
        while got[0] <= base + k:
            ex.spin_once(timeout_sec=1.0)
        if k >= 200:                       # warm-up
            times.append(time.perf_counter() - t0)
    print(f'{statistics.median(times) * 1e6:.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
