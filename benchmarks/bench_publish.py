"""CPU cost of one rclpy publish per contract topic: message object vs pre-serialized CDR bytes (issue 7).

    .venv/bin/python benchmarks/bench_publish.py [--n 2000]      # spawns its own subscriber process

For every topic the plant and the controller publish on each lockstep step, one publisher in this process and
one matched subscriber (raw, the contract's QoS, EventsExecutor) in a child process. Per topic it reports, in
microseconds per message:
  fill        C.fill_* into the node's preallocated message (what the node does before publish today)
  publish_msg publish(msg): rosidl Python->C conversion + rmw serialization + the DDS write
  serialize   rclpy.serialization.serialize_message(msg) (conversion + serialization, no DDS)
  publish_raw publish(bytes): the DDS write of ready CDR bytes (rclpy calls publish_raw for bytes)
  write       hev_msgs_py.cdr_write: the record -> CDR bytes, pure Python (if the module exists)
Times are process CPU (time.process_time, all threads of this process: Fast DDS's own threads that handle the
subscriber's acknowledgements are included) over the whole timed loop, divided by the message count; and the
median wall time inside the publish call (perf_counter); each the least of 3 repetitions. Run it as the graph runs
its nodes, with PYTHONOPTIMIZE=1 (hev_experiments.graph sets it: rosidl's field setters skip their asserts).
Nothing here is a test.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

# the topics each node publishes every lockstep step, in the nodes' publishing order
PLANT_TOPICS = ('/hev/driver/pedal', '/hev/vehicle/odom', '/hev/battery/state', '/hev/powertrain/state',
                '/hev/vehicle/accel', '/hev/plant/diagnostics', '/clock')
CTRL_TOPICS = ('/hev/ecms/torque_cmd', '/hev/ecms/equivalence_factor', '/hev/ecms/mode')
REPS = 3


def _qos(topic):
    from hev_msgs_py import qos as Q
    return Q.qos_for(topic)


def subscriber(topics):
    """Child: raw subscriptions on the topics, counting messages; prints its CPU per message at the end."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from hev_msgs_py import topics as T
    rclpy.init()
    node = rclpy.create_node('bench_publish_sub')
    count = [0]

    def cb(_m):
        count[0] += 1
    for t in topics:
        node.create_subscription(T.spec(t).msg_class(), t, cb, _qos(t), raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except Exception:  # noqa: BLE001 - stopped by a signal
        pass
    return 0


def samples(i):
    """Realistic records of step i (values vary so no cache or constant folding flatters a path)."""
    from hev_msgs_py.data import (BatterySample, PedalSample, PlantDiagnostics, PowertrainSample, TorqueCommand,
                                  VehicleMotion)
    s = 1_000_000_000 + 20_000_000 * i
    x = 1.0 + (i % 97) / 97.0
    return {
        'pedal': PedalSample(s, 0.25 * x, 0.0, 0),
        'motion': VehicleMotion(s, 8.3 * x, 0.41 * x, 1234.5 * x),
        'battery': BatterySample(s, 0.6 * x, 598.7 * x, 112.3 * x, 40.0),
        'powertrain': PowertrainSample(s, 3, True, 157.1 * x, 410.2 * x, 201.3 * x, -82.5 * x, 27.3 * x, 0.0),
        'diagnostics': PlantDiagnostics(s, 3.217 * x, 1041.87 * x, 61234.5 * x, 0.0, 12345.6 * x, 4, 0,
                                        {'soc': 0.6012345678 * x}),
        'command': TorqueCommand(s, 410.2 * x, -82.5 * x, 0.0, True),
        'ef': 2.61 * x, 'mode': 4,
    }


def fillers():
    """topic -> (message, fill(msg, samples) -> msg), as the nodes fill their preallocated messages."""
    from hev_msgs_py import convert as C
    from hev_msgs_py import topics as T

    def scalar(key, cast):
        def f(m, s):
            m.data = cast(s[key])
            return m
        return f
    fill = {
        T.PEDAL: lambda m, s: C.fill_pedal(m, s['pedal']),
        T.ODOM: lambda m, s: C.fill_odom(m, s['motion']),
        T.BATTERY: lambda m, s: C.fill_battery(m, s['battery']),
        T.POWERTRAIN: lambda m, s: C.fill_powertrain(m, s['powertrain']),
        T.ACCEL: lambda m, s: C.fill_accel(m, s['motion']),
        T.PLANT_DIAGNOSTICS: lambda m, s: C.fill_diagnostics(m, s['diagnostics']),
        T.CLOCK: lambda m, s: C.clock_msg(s['pedal'].stamp_ns, m),
        T.TORQUE_CMD: lambda m, s: C.fill_command(m, s['command']),
        T.EQUIVALENCE_FACTOR: scalar('ef', float),
        T.MODE: scalar('mode', int),
    }
    return {t: (T.spec(t).msg_class()(), f) for t, f in fill.items()}


def writers():
    """topic -> write(samples) -> bytes with hev_msgs_py.cdr_write, or {} if the module does not exist yet."""
    try:
        from hev_msgs_py import cdr_write as W
    except ImportError:
        return {}
    from hev_msgs_py import topics as T
    w = {T.PEDAL: W.PedalWriter(), T.ODOM: W.OdomWriter(), T.BATTERY: W.BatteryWriter(),
         T.POWERTRAIN: W.PowertrainWriter(), T.ACCEL: W.AccelWriter(), T.PLANT_DIAGNOSTICS: W.DiagnosticsWriter(),
         T.CLOCK: W.ClockWriter(), T.TORQUE_CMD: W.CommandWriter(), T.EQUIVALENCE_FACTOR: W.Float64Writer(),
         T.MODE: W.UInt8Writer()}
    key = {T.PEDAL: 'pedal', T.ODOM: 'motion', T.BATTERY: 'battery', T.POWERTRAIN: 'powertrain', T.ACCEL: 'motion',
           T.PLANT_DIAGNOSTICS: 'diagnostics', T.TORQUE_CMD: 'command', T.EQUIVALENCE_FACTOR: 'ef',
           T.MODE: 'mode'}
    out = {}
    for t, wr in w.items():
        if t == T.CLOCK:
            out[t] = lambda s, wr=wr: wr.write(s['pedal'].stamp_ns)
        else:
            out[t] = lambda s, wr=wr, k=key[t]: wr.write(s[k])
    return out


def _timed(fn, n, pre, pause=False, every=10):
    """(process CPU us / call, median wall us inside fn) over n calls; `pre(i)` prepares the arguments first.

    With `pause`, every `every` calls (10: about the messages of one lockstep step) the loop sleeps 1 ms so that the
    subscriber process drains its queue, as it does in lockstep while the publisher waits for the answer. A
    sleep costs no CPU; Fast DDS's own threads (acknowledgements, heartbeats) run in it and count in the total.
    (wait_for_all_acked is no use here: Fast DDS acknowledges on its heartbeat period, ~1 s measured.)"""
    args = [pre(i) for i in range(n)]
    walls = []
    c0 = time.process_time()
    for i in range(n):
        a = args[i]
        t0 = time.perf_counter()
        fn(a)
        walls.append(time.perf_counter() - t0)
        if pause and i % every == every - 1:
            time.sleep(0.001)
    cpu = time.process_time() - c0
    return cpu / n * 1e6, statistics.median(walls) * 1e6


def bench(n):
    import rclpy
    from rclpy.serialization import serialize_message

    from hev_msgs_py import topics as T
    topics = PLANT_TOPICS + CTRL_TOPICS
    env = dict(os.environ)
    child = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--subscriber'], env=env,
                             start_new_session=True)
    try:
        rclpy.init()
        node = rclpy.create_node('bench_publish_pub')
        pubs = {t: node.create_publisher(T.spec(t).msg_class(), t, _qos(t)) for t in topics}
        deadline = time.monotonic() + 60
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline:
                raise RuntimeError('subscriber did not match within 60 s')
            time.sleep(0.05)
        time.sleep(0.5)
        fills, wr = fillers(), writers()
        rows = {}
        noop = _timed(lambda a: None, n, lambda i: None, True)[0]
        print(f'timing loop alone (with its pauses): {noop:.1f} us CPU per call (included in the figures below)')
        for t in topics:
            msg, fill = fills[t]
            pub = pubs[t]
            for _ in range(200):                                    # warm-up (200: discovery/ack traffic settles)
                pub.publish(fill(msg, samples(0)))
            time.sleep(0.2)
            r = {}
            # each figure: the least of REPS repetitions (3: other sessions' load only ever adds time)
            best = lambda f: tuple(min(x) for x in zip(*[f() for _ in range(REPS)]))  # noqa: E731
            r['fill'] = best(lambda: _timed(lambda s: fill(msg, s), n, samples))[0]
            r['publish_msg'] = best(lambda: _timed(lambda m: pub.publish(m), n,
                                                   lambda i: fill(msg.__class__(), samples(i)), True))
            r['serialize'] = best(lambda: _timed(serialize_message, n,
                                                 lambda i: fill(msg.__class__(), samples(i))))[0]
            r['publish_raw'] = best(lambda: _timed(lambda b: pub.publish(b), n,
                                                   lambda i: serialize_message(fill(msg.__class__(), samples(i))),
                                                   True))
            if t in wr:
                r['write'] = best(lambda: _timed(wr[t], n, samples))[0]
            rows[t] = r
            print(f'{t:32s} fill {r["fill"]:6.1f}  publish(msg) {r["publish_msg"][0]:6.1f} (in-call '
                  f'{r["publish_msg"][1]:5.1f})  serialize {r["serialize"]:6.1f}  publish(bytes) '
                  f'{r["publish_raw"][0]:6.1f} (in-call {r["publish_raw"][1]:5.1f})' +
                  (f'  cdr_write {r["write"]:5.1f}' if 'write' in r else ''), flush=True)
        summary = {}
        for who, ts in (('plant', PLANT_TOPICS), ('controller', CTRL_TOPICS)):
            old = sum(rows[t]['fill'] + rows[t]['publish_msg'][0] for t in ts)
            new_ser = sum(rows[t]['publish_raw'][0] + rows[t].get('write', rows[t]['serialize']) for t in ts)
            summary[who] = {'msg_us': round(old, 1), 'cdr_us': round(new_ser, 1)}
            print(f'{who}: per step fill+publish(msg) {old:.0f} us; write+publish(bytes) {new_ser:.0f} us '
                  f'({(1 - new_ser / old) * 100:.0f} % less)' + ('' if wr else ' [write = serialize_message]'))
        print('JSON ' + json.dumps(summary), flush=True)          # for run_all.py
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        child.terminate()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--n', type=int, default=2000, help='messages per topic, path and repetition (2000: ~0.1 s each)')
    ap.add_argument('--subscriber', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if 'ROS_DOMAIN_ID' not in os.environ:          # a private domain (the graph benchmarks use 150-229)
        os.environ['ROS_DOMAIN_ID'] = str(100 + os.getpid() % 40)
    if a.subscriber:
        return subscriber(PLANT_TOPICS + CTRL_TOPICS)
    return bench(a.n)


if __name__ == '__main__':
    raise SystemExit(main())
