"""CPU per message of a node's trusted input (issue 14: the sender check) against a plain rclpy raw subscription.

    .venv/bin/python benchmarks/bench_sender.py [--mode ping|flood] [--n 20000] [--reps 3] [--executor events|single]

Two processes: this one subscribes, a child publishes ``--n`` pedal messages (CDR bytes, reliable keep-all, the
contract's QoS) as fast as the subscriber takes them. The subscriber is an HevNode-like node in turn with
``trust_senders`` true (``hev_node_base.sender``: a Waitable taking each message with its GID through ctypes, then
``hev_msgs_py.join.SenderGate``) and false (an rclpy ``raw=True`` subscription); the figure is the subscriber
process's CPU time (user + system, from getrusage: what other processes on a loaded machine disturb least) per
message received, alternating the two paths.

``--mode ping`` (the default) is the lockstep pattern instead: one process, the publisher (a node named plant_sim in
a context of its own) publishes ONE message, the subscriber's executor spins until it has handled it, and so on
``--n`` times; the figure is the process's CPU per message (publisher and subscriber: the same for both paths, so the
difference is the check). ``--mode flood`` is the two-process flood above; under a flood the slower path also lets
the reader's queue grow, which makes each take slower, so its ratio overstates the per-message cost.
Nothing is written to results.md. Not a test.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

S = 1_000_000_000
DT = 20_000_000


def publisher(n: int) -> int:
    import rclpy
    from rclpy.node import Node

    from hev_msgs_py import cdr_write
    from hev_msgs_py import topics as T
    from hev_msgs_py.data import PedalSample
    from hev_msgs_py.qos import qos_for
    rclpy.init()
    node = Node('plant_sim')                     # the wired publisher of the pedal topic
    pub = node.create_publisher(T.spec(T.PEDAL).msg_class(), T.PEDAL, qos_for(T.PEDAL))
    while pub.get_subscription_count() < 1:
        time.sleep(0.01)
    time.sleep(0.5)                              # the subscriber's graph learns this node's name
    w = cdr_write.writer(T.PEDAL)
    for k in range(n):
        pub.publish(w.write(PedalSample(k * DT, 0.3, 0.0)))
    pub.wait_for_all_acked()
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def one(n: int, trust: bool, executor: str) -> float:
    import rclpy
    from rclpy.parameter import Parameter

    from hev_msgs_py import topics as T
    from hev_node_base.node import HevNode, make_executor
    ctx = rclpy.Context()
    # a fresh domain per run: the previous run's publisher (also named plant_sim) may still be in the graph, and
    # the gate would rightly reject the new one as 'name taken' (graph benchmarks: 150-231; UDP ports allow <= 232)
    one.runs = getattr(one, 'runs', 0) + 1
    domain = 200 + (os.getpid() + one.runs) % 32
    rclpy.init(context=ctx, domain_id=domain)
    node = HevNode('bench_sender_sub', context=ctx, parameter_overrides=[Parameter('trust_senders', value=trust)])
    got = [0]

    def on_raw(raw):
        got[0] += 1
    node.trusted_input(T.PEDAL, on_raw)
    ex = make_executor(executor, ctx)
    ex.add_node(node)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    child = subprocess.Popen([sys.executable, __file__, '--publish', str(n)], env=env)
    while got[0] < 1:
        ex.spin_once(timeout_sec=0.1)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    k0 = got[0]
    # until all n came or the publisher is done and nothing more comes (a keep-last reader that overflows under
    # the flood loses samples, with either path: the figure is per message received)
    last, seen = time.monotonic(), got[0]
    while got[0] < n and (child.poll() is None or time.monotonic() - last < 1.0):
        ex.spin_once(timeout_sec=0.05)
        if got[0] != seen:
            last, seen = time.monotonic(), got[0]
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    child.wait(timeout=600)
    if got[0] < n:
        print(f'  ({n - got[0]} of {n} messages lost to the reader queue under the flood)', flush=True)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return cpu / (n - k0) * 1e6


def one_ping(n: int, trust: bool, executor: str) -> float:
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from hev_msgs_py import cdr_write
    from hev_msgs_py import topics as T
    from hev_msgs_py.data import PedalSample
    from hev_msgs_py.qos import qos_for
    from hev_node_base.node import HevNode, make_executor
    one_ping.runs = getattr(one_ping, 'runs', 0) + 1
    domain = 200 + (os.getpid() + one_ping.runs) % 32          # a fresh domain per run, as in one()
    pctx, sctx = rclpy.Context(), rclpy.Context()
    rclpy.init(context=pctx, domain_id=domain)
    rclpy.init(context=sctx, domain_id=domain)
    pnode = Node('plant_sim', context=pctx)                    # the wired publisher of the pedal topic
    pub = pnode.create_publisher(T.spec(T.PEDAL).msg_class(), T.PEDAL, qos_for(T.PEDAL))
    node = HevNode('bench_sender_sub', context=sctx, parameter_overrides=[Parameter('trust_senders', value=trust)])
    got = [0]

    def on_raw(raw):
        got[0] += 1
    node.trusted_input(T.PEDAL, on_raw)
    ex = make_executor(executor, sctx)
    ex.add_node(node)
    w = cdr_write.writer(T.PEDAL)
    k = 0

    def send_and_handle(cap_s: float = 30.0):
        nonlocal k
        want = got[0] + 1
        pub.publish(w.write(PedalSample(k * DT, 0.3, 0.0)))
        k += 1
        t0 = time.monotonic()
        while got[0] < want:
            ex.spin_once(timeout_sec=0.1)
            if time.monotonic() - t0 > cap_s:
                raise RuntimeError(f'message {k} not handled within {cap_s:g} s')
    t0 = time.monotonic()
    while got[0] < 1:             # matched, and the gate has pinned the publisher (the first messages are held)
        pub.publish(w.write(PedalSample(k * DT, 0.3, 0.0)))
        k += 1
        ex.spin_once(timeout_sec=0.1)
        if time.monotonic() - t0 > 60:
            raise RuntimeError('the subscriber got no message within 60 s')
    for _ in range(200):          # warm-up
        send_and_handle()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    for _ in range(n):
        send_and_handle()
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    ex.shutdown()
    node.destroy_node()
    pnode.destroy_node()
    rclpy.try_shutdown(context=sctx)
    rclpy.try_shutdown(context=pctx)
    return cpu / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--n', type=int, default=20000)
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--mode', choices=('ping', 'flood'), default='ping')
    ap.add_argument('--publish', type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.publish:
        return publisher(a.publish)
    rows = {True: [], False: []}
    for _ in range(a.reps):
        for trust in (True, False):
            us = (one_ping if a.mode == 'ping' else one)(a.n, trust, a.executor)
            rows[trust].append(us)
            print(f"trust_senders {'true ' if trust else 'false'}: {us:6.1f} us CPU per message "
                  f"(load1 {os.getloadavg()[0]:.1f})", flush=True)
    on, off = statistics.median(rows[True]), statistics.median(rows[False])
    print(f'median over {a.reps}: trusted {on:.1f} us, plain {off:.1f} us per message: +{on - off:.1f} us '
          f'({on / off:.2f}x), {a.executor} executor, {a.mode}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
