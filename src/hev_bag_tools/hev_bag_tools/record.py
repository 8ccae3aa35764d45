"""``hev_bag_record``: record contract topics into a rosbag2 MCAP bag; ``Recorder`` for in-process use.

    hev_bag_record -o runs/bag1 [--topics /hev/vehicle/odom ...] [--overwrite] [--duration S]
                   [--idle-timeout S] [--executor events|single] [--ros-args ...]

Subscriptions are raw (CDR bytes, no deserialization) with each topic's contract QoS. Per message:
``log_time`` = receive time (``time.time_ns()``, system clock — what rosbag2 records without sim time);
``publish_time`` = the message's header stamp (sim time) for the contract's stamped types and Clock, read
straight from the CDR bytes (the first 8 bytes after the encapsulation header: ~0.3 µs instead of ~20 µs for a
deserialize), else = log_time. The bag's QoS is the contract QoS (one source of truth; it is also what the
recorder subscribes with).

SIGINT/SIGTERM (and --duration / --idle-timeout) finish the bag (last chunk, summary, indexes, metadata.yaml)
and exit 0. A steady-clock timer every ``flush_period_s`` closes a chunk older than the writer's chunk interval,
so a SIGKILL loses < 1 s (bag_writer docstring). Exit codes: 0 ok, 1 bag error (e.g. exists), 2 usage.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Iterable

from hev_msgs_py import topics as T

from .bag_writer import BagWriter
from .cli_util import finite_float, init_error_message, split_ros_args
from .errors import BagError
from .inproc import cdr_stamp_ns, contract_topics, stamp_offset

#: steady-clock period of the chunk-age check; with the writer's 0.8 s interval a chunk is closed at most
#: 0.9 s after its first message (loss bound on SIGKILL).
DEFAULT_FLUSH_PERIOD_S = 0.1


#: reader-side history depth at least this: a best-effort topic (/clock, depth 1 in the contract) would otherwise
#: drop every sample that arrives while the recorder is busy with another one (measured: 15 % of /clock lost at
#: 5000 msg/s). The depth of a subscription is local (no QoS-compatibility rule involves it), so the contract's
#: reliability/durability are kept and what the bag records as offered QoS is still the contract's.
MIN_RECORD_DEPTH = 500


def recording_qos(q):
    """The contract profile ``q`` with the subscription history depth raised to MIN_RECORD_DEPTH."""
    from rclpy.qos import HistoryPolicy, QoSProfile
    if q.history == HistoryPolicy.KEEP_LAST and q.depth < MIN_RECORD_DEPTH:
        return QoSProfile(history=q.history, depth=MIN_RECORD_DEPTH, reliability=q.reliability,
                          durability=q.durability, deadline=q.deadline, lifespan=q.lifespan,
                          liveliness=q.liveliness, liveliness_lease_duration=q.liveliness_lease_duration)
    return q


class Recorder:
    """Records ``topics`` (default DEFAULT_RECORD_TOPICS) seen by ``node`` into ``out`` (a path or a BagWriter).

    Attaches raw subscriptions and a steady-clock flush timer to the node; the caller spins the node. ``close()``
    destroys them and finishes the bag.
    """

    def __init__(self, node, out, topics: Iterable[str] | None = None, *, overwrite: bool = False,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S, now_ns=time.time_ns, **writer_kw):
        from rclpy.clock import Clock, ClockType

        from hev_msgs_py.qos import qos_for
        names = list(T.DEFAULT_RECORD_TOPICS if topics is None else topics)
        for n in names:
            if n not in T.TOPICS:
                raise BagError(f'topic {n!r} is not in the hev_msgs_py contract; known: {", ".join(T.TOPICS)}')
        self.node = node
        self.writer = out if isinstance(out, BagWriter) else BagWriter(out, contract_topics(names),
                                                                      overwrite=overwrite, **writer_kw)
        self._now = now_ns
        self.last_message_ns: int | None = None
        self._subs = []
        for n in names:
            spec = T.spec(n)
            cid = self.writer.add_topic(next(t for t in contract_topics([n])))
            self._subs.append(node.create_subscription(spec.msg_class(), n, self._callback(cid, stamp_offset(n)),
                                                       recording_qos(qos_for(n)), raw=True))
        self._timer = node.create_timer(flush_period_s, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.closed = False

    def _callback(self, cid: int, stamped: bool):
        write = self.writer.write_channel
        now = self._now
        if stamped:
            def cb(data, _cid=cid):
                t = now()
                write(_cid, data, t, cdr_stamp_ns(data))
                self.last_message_ns = t
        else:
            def cb(data, _cid=cid):
                t = now()
                write(_cid, data, t, t)
                self.last_message_ns = t
        return cb

    def _on_timer(self) -> None:
        if not self.closed:
            self.writer.flush_if_due(self._now())

    @property
    def message_count(self) -> int:
        return self.writer.message_count()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for s in self._subs:
            self.node.destroy_subscription(s)
        self.node.destroy_timer(self._timer)
        self.writer.close()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='hev_bag_record', description=__doc__.split('\n\n')[0])
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('--topics', nargs='+', default=None, help='contract topics (default: all of the contract)')
    p.add_argument('--overwrite', action='store_true', help='replace an existing bag directory')
    p.add_argument('--duration', type=finite_float, default=None, help='stop after this many seconds (wall clock)')
    p.add_argument('--idle-timeout', type=finite_float, default=None,
                   help='stop when no message arrived for this many seconds (after the first one)')
    p.add_argument('--executor', choices=('events', 'single'), default='events',
                   help='rclpy.experimental.EventsExecutor (default, fastest) or SingleThreadedExecutor')
    p.add_argument('--node-name', default='hev_bag_record')
    return p


def main(argv=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ours, ros_args = split_ros_args(sys.argv[1:] if argv is None else list(argv))
    args = _parser().parse_args(ours)
    for name, v in (('--duration', args.duration), ('--idle-timeout', args.idle_timeout)):
        if v is not None and not v > 0:
            print(f'hev_bag_record: {name}: got {v}, expected > 0 seconds', file=sys.stderr)
            return 2

    stop = {'why': None}

    def on_signal(signum, _frame):
        stop['why'] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    ctx = rclpy.Context()
    try:
        rclpy.init(args=['hev_bag_record', *ros_args], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:   # rclpy's RCLError: bad --ros-args
        print(f'hev_bag_record: ROS arguments: {init_error_message(exc)}', file=sys.stderr)
        return 2
    rec = None
    try:
        from rclpy.node import Node
        node = Node(args.node_name, context=ctx)
        try:
            rec = Recorder(node, args.output, args.topics, overwrite=args.overwrite)
        except BagError as exc:
            print(f'hev_bag_record: {exc}', file=sys.stderr)
            return 1
        if args.executor == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=ctx)
        else:
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        from rclpy.clock import Clock, ClockType
        from rclpy.task import Future
        done = Future()
        t_start = time.monotonic()

        def check():
            now = time.monotonic()
            if stop['why'] is None and args.duration is not None and now - t_start >= args.duration:
                stop['why'] = 'duration'
            if (stop['why'] is None and args.idle_timeout is not None and rec.last_message_ns is not None
                    and (time.time_ns() - rec.last_message_ns) / 1e9 >= args.idle_timeout):
                stop['why'] = 'idle'
            if stop['why'] is not None and not done.done():
                done.set_result(stop['why'])

        node.create_timer(0.05, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        print(f'hev_bag_record: recording {len(rec.writer.topics)} topic(s) to {rec.writer.path}',
              file=sys.stderr, flush=True)
        # (EventsExecutor.spin_until_future_complete does not return when a Python Future completes from a
        # timer callback — measured with rclpy 7.1.6 — so poll with a bounded spin instead.)
        while not done.done():
            executor.spin_once(timeout_sec=0.1)
        # drain what DDS already delivered (acknowledged to the publishers) before the bag is finished
        drain_end, last = time.monotonic() + 2.0, -1
        while rec.message_count != last and time.monotonic() < drain_end:
            last = rec.message_count
            executor.spin_once(timeout_sec=0.05)
        rec.close()
        counts = ', '.join(f'{t} {rec.writer.message_count(t)}' for t in rec.writer.topics)
        print(f'hev_bag_record: stopped ({stop["why"]}); wrote {rec.message_count} message(s) to '
              f'{rec.writer.path} [{counts}]', file=sys.stderr, flush=True)
        executor.shutdown()
        node.destroy_node()
        return 0
    finally:
        if rec is not None and not rec.closed:
            rec.close()
        rclpy.try_shutdown(context=ctx)


if __name__ == '__main__':
    sys.exit(main())
