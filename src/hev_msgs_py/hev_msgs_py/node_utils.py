"""What every node of the graph shares: the main() life cycle, contract publishers/subscriptions, and the
lockstep join of several topics by stamp.

Modelled on ros2/examples: a small Node subclass per node and a ``main()`` that inits, spins and shuts down
cleanly on Ctrl-C. ``run_node`` adds what a graph runner needs: an exit code (a node can finish on its own,
e.g. the plant at the end of the cycle), a clean exit on SIGINT/SIGTERM, and a faster executor for lockstep.
"""
from __future__ import annotations

import os
import signal
import sys
from typing import Callable

import rclpy
import rclpy.signals
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from . import qos as Q
from . import topics as T

#: Environment variable choosing the executor of run_node: 'events' (rclpy.experimental.EventsExecutor, the
#: default: its C++ event queue costs ~40 % less per message than the wait-set executor, measured 362 vs 545 us
#: for a two-process publish->reply round trip here) or 'single' (SingleThreadedExecutor).
EXECUTOR_ENV = 'HEV_EXECUTOR'

#: Bound of the wait for acknowledgements at exit [s] (all topics together). After SIGINT (a normal stop): 10 s, far
#: more than a CPU-starved recorder needs to drain its backlog (measured < 2 s at the end of a full CCBC run).
#: After SIGTERM (the graph is being torn down after a failure; a dead subscriber never acknowledges): 1 s.
ACK_WAIT_S = 10.0
ACK_WAIT_TERM_S = 1.0


class NodeExit(Exception):
    """Raised inside a callback to end the node's spin with an exit code (0 = finished normally)."""

    def __init__(self, code: int = 0, message: str = ''):
        super().__init__(message)
        self.code = code
        self.message = message


class HevNode(Node):
    """Node base: contract-typed publishers/subscriptions and a way to finish with an exit code."""

    def __init__(self, name: str, **kwargs):
        kwargs.setdefault('enable_rosout', True)
        super().__init__(name, **kwargs)
        self.exit_code: int | None = None
        self.exit_message = ''
        self._contract_pubs: dict[str, object] = {}
        self._contract_subs: dict[str, object] = {}
        # Nodes this node's outputs must reach before it produces its first output (lockstep start-up): a
        # comma-separated list of node names, e.g. "ecms_controller,style_recognizer,hev_bag_record". The
        # contract says which of them subscribes to which topic (TopicSpec.subscribers).
        self.declare_parameter('wait_for_nodes', '')

    @property
    def wait_for_nodes(self) -> tuple[str, ...]:
        raw = self.get_parameter('wait_for_nodes').value or ''
        return tuple(sorted({n.strip() for n in str(raw).split(',') if n.strip()}))

    def contract_publisher(self, topic: str):
        s = T.spec(topic)
        pub = self.create_publisher(s.msg_class(), topic, Q.PROFILES[s.qos])
        self._contract_pubs[topic] = pub
        return pub

    def unmatched_outputs(self) -> list[str]:
        """Contract publishers of this node that have fewer matched subscriptions than the waited-for nodes
        subscribing to them (empty list = every output reaches everyone it must)."""
        wanted = set(self.wait_for_nodes)
        missing = []
        for topic, pub in self._contract_pubs.items():
            need = len(wanted & set(T.spec(topic).subscribers))
            if need and pub.get_subscription_count() < need:
                missing.append(f'{topic} ({pub.get_subscription_count()}/{need})')
        return missing

    def unmatched_inputs(self) -> list[str]:
        """Contract subscriptions of this node whose publisher (per the contract) is a waited-for node but which have
        no matched publisher yet. A lockstep node that must not act before it hears a peer (the controller and the
        recogniser's estimates) checks this as well as ``unmatched_outputs``: a writer that counts our reader as
        matched does not mean our reader has matched the writer (discovery is per endpoint and asynchronous)."""
        wanted = set(self.wait_for_nodes)
        return [f'{topic} (publisher {T.spec(topic).publisher})' for topic, sub in self._contract_subs.items()
                if T.spec(topic).publisher in wanted and sub.get_publisher_count() < 1]

    def contract_subscription(self, topic: str, callback: Callable, raw: bool = False):
        s = T.spec(topic)
        sub = self.create_subscription(s.msg_class(), topic, callback, Q.PROFILES[s.qos], raw=raw)
        self._contract_subs[topic] = sub
        return sub

    def wait_for_outputs_acked(self, timeout_s: float = 10.0) -> list[str]:
        """Block until every reliable contract publisher's samples are acknowledged by all matched subscribers
        (a recorder that lags behind gets everything before this node exits), at most ``timeout_s`` in all (a
        killed subscriber never acknowledges); returns the topics that timed out."""
        import time as _time

        from rclpy.duration import Duration
        late = []
        deadline = _time.monotonic() + timeout_s
        for topic, pub in self._contract_pubs.items():
            left = max(0.0, deadline - _time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(topic)
        return late

    def finish(self, code: int = 0, message: str = ''):
        """Ask the spin loop to stop after the current callback (no exception through the executor)."""
        self.exit_code = code
        self.exit_message = message


def _make_executor(context):
    kind = os.environ.get(EXECUTOR_ENV, 'events')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except Exception:  # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor(context=context)


def spin_node(node: HevNode, executor, poll_s: float = 0.1) -> int:
    """Spin until the node calls finish() or the context shuts down; return the exit code."""
    while rclpy.ok(context=node.context) and node.exit_code is None:
        executor.spin_once(timeout_sec=poll_s)
    return node.exit_code or 0


def ros_init_error(exc) -> str:
    """rcl's init error in one line without its C source locations ("..., at /project/src/rcl/arguments.c:415")."""
    import re
    msg = ' '.join(str(exc).split())
    return re.sub(r',? at /\S+\.c:\d+', '', msg).strip()


def check_parameter_overrides(node: Node) -> None:
    """A parameter given to the node (``-p name:=value``, ``--params-file``) that it does not declare is a user
    mistake (a typo such as ``lamda_style`` would otherwise be silently ignored): ValueError naming it and the
    node's parameters. ``qos_overrides.*`` (rclpy's QoS overrides) are left to rclpy."""
    overrides = getattr(node, '_parameter_overrides', None) or {}
    unknown = sorted(n for n in overrides if not n.startswith('qos_overrides.') and not node.has_parameter(n))
    if unknown:
        known = sorted(node.list_parameters([], 0).names)
        name = unknown[0]
        raise ValueError(f"{node.get_name()} parameters: key '{name}': got {overrides[name].value!r}, expected a "
                         f"parameter of {node.get_name()}: {', '.join(known)}"
                         + (f' (also unknown: {", ".join(unknown[1:])})' if len(unknown) > 1 else ''))


def run_node(factory: Callable[..., HevNode], args=None) -> int:
    """init -> create node -> spin -> clean shutdown, returning the exit code.

    SIGINT/SIGTERM (Ctrl-C, or a graph runner stopping the node) end the spin; the node then waits (bounded:
    ``ACK_WAIT_S`` after SIGINT, ``ACK_WAIT_TERM_S`` after SIGTERM — the escalation ``ros2 launch`` and hev-run use
    when something already failed) until its reliable outputs are acknowledged by every matched subscriber — a
    recorder gets the last messages — and exits 0. A node that finishes on its own (``finish()``) does the same with its own exit code. A user error
    (ValueError or a ROS parameter error with a clear message, e.g. a bad parameter or config file) is printed
    without a traceback and exits 2.
    """
    try:
        rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except RuntimeError as exc:   # rclpy's RCLError: a malformed --ros-args rule or an unparsable --params-file
        print(f'error: ROS arguments: {ros_init_error(exc)}', file=sys.stderr)
        return 2
    context = rclpy.get_default_context()
    holder: dict = {'node': None, 'signal': None}

    def _on_signal(signum, _frame):
        holder['signal'] = signum
        node = holder['node']
        if node is not None and node.exit_code is None:
            node.finish(0)
        elif node is None:
            raise KeyboardInterrupt
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        node = factory()
        holder['node'] = node
        check_parameter_overrides(node)
        executor = _make_executor(context)
        executor.add_node(node)
        code = spin_node(node, executor)
        if rclpy.ok(context=context):
            late = node.wait_for_outputs_acked(ACK_WAIT_TERM_S if holder['signal'] == signal.SIGTERM
                                               else ACK_WAIT_S)
            if late:
                node.get_logger().warning(f'exiting with unacknowledged samples on {late}')
        if node.exit_message:
            (node.get_logger().info if code == 0 else node.get_logger().error)(node.exit_message)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except (ValueError, ParameterException) as exc:
        # user mistakes (a bad parameter value or type, a bad config file) carry their own clear message
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return code


class StampJoin:
    """Collects messages of several topics and releases them as one set per stamp, in stamp order.

    Lockstep nodes need "all inputs of step k" before they act; messages of one step can arrive in any order
    and interleave with the next step's, so they are keyed by their integer-nanosecond stamp. ``add`` returns
    the completed set (a dict topic -> record) when the last missing topic of that stamp arrives, else None.
    A second record of a topic for a stamp still pending replaces the first (counted in ``duplicates``).

    Memory stays bounded whatever the publishers send (issue 9, hostile publishers); every record or set that is
    not released is counted in ``dropped`` and, by reason, in ``dropped_by_reason``:

    - ``late``: a record for a stamp <= the last released one (a duplicate of an answered step, a stamp from the
      past); sets are released in stamp order only.
    - ``incomplete``: pending sets older than a set that completes (a lost message: that step can never
      complete), and pending sets more than ``max_ahead_ns`` after it (see ``ahead``).
    - ``ahead``: a record stamped more than ``max_ahead_ns`` after the last released stamp (a far-future stamp,
      e.g. 1e18 ns or a wall-clock stamp on a sim-time graph). Released, it would make every later in-time set
      ``late``. Default 10 s: a lockstep plant is one step (0.02 s) ahead of the last released set, a realtime
      one a few steps; 10 s also covers one input topic lagging the others by seconds (a starved recorder's bag),
      and bounds what one bad-but-complete set can cost: 10 s of dropped inputs. Before the first release there
      is no reference time, so the first complete set is taken as it is. ``max_ahead_ns=None``: no window (an
      offline reader of a trusted recording may prefer that to dropping data after a jump in time).
    - ``overflow``: more than ``max_pending`` incomplete sets: the OLDEST is dropped. Default 1000 sets (20 s of
      50 Hz steps; 0.5 MB measured with tracemalloc for three of four records each): a lockstep node never has
      more than two incomplete sets, so only a flood of distinct stamps inside the ``ahead`` window reaches it.
      Why the oldest: newer data is the one still completing, and dropping the newest instead would let a flood
      of never-completing stamps below the next real step block every later set for good.

    ``pending`` is the current number of incomplete sets, ``pending_high`` the most there ever were.
    """

    __slots__ = ('topics', '_pending', 'last_released', 'dropped', 'dropped_by_reason', 'duplicates',
                 'max_pending', 'max_ahead_ns', '_limit', 'pending_high', '_reported')

    #: defaults of the bounds (see the class docstring for why these values)
    MAX_PENDING = 1000
    MAX_AHEAD_NS = 10_000_000_000
    REASONS = ('late', 'incomplete', 'ahead', 'overflow')

    def __init__(self, topics, max_pending: int = MAX_PENDING, max_ahead_ns: int | None = MAX_AHEAD_NS):
        self.topics = tuple(topics)
        if int(max_pending) < 1 or (max_ahead_ns is not None and int(max_ahead_ns) < 0):
            raise ValueError(f'StampJoin: max_pending {max_pending!r} must be >= 1 and max_ahead_ns '
                             f'{max_ahead_ns!r} >= 0 (or None: no window)')
        self.max_pending = int(max_pending)
        self.max_ahead_ns = None if max_ahead_ns is None else int(max_ahead_ns)
        self._pending: dict[int, dict] = {}
        self.last_released = -1
        self._limit = None                 # newest stamp accepted: last_released + max_ahead_ns (None: no release yet)
        self.dropped = 0
        self.dropped_by_reason = dict.fromkeys(self.REASONS, 0)
        self.duplicates = 0
        self.pending_high = 0
        self._reported: dict = {}

    @property
    def pending(self) -> int:
        return len(self._pending)

    def new_rejections(self) -> dict:
        """{reason: count} of the drops (and 'duplicate' replacements) since the previous call, for a node's log."""
        now = dict(self.dropped_by_reason, duplicate=self.duplicates)
        seen = self._reported
        self._reported = now
        return {k: n - seen.get(k, 0) for k, n in now.items() if n != seen.get(k, 0)}

    def _drop(self, reason: str, n: int = 1):
        self.dropped += n
        self.dropped_by_reason[reason] += n

    def add(self, topic: str, stamp: int, record):
        if stamp <= self.last_released:
            self._drop('late')
            return None
        if self._limit is not None and stamp > self._limit:
            self._drop('ahead')
            return None
        pending = self._pending
        slot = pending.get(stamp)
        if slot is None:
            slot = pending[stamp] = {}
            if len(pending) > self.max_pending:
                oldest = min(pending)
                del pending[oldest]
                self._drop('overflow')
                if oldest == stamp:
                    return None
            if len(pending) > self.pending_high:
                self.pending_high = len(pending)
        elif topic in slot:
            self.duplicates += 1
        slot[topic] = record
        if len(slot) < len(self.topics):
            return None
        del pending[stamp]
        self.last_released = stamp
        if self.max_ahead_ns is not None:
            self._limit = stamp + self.max_ahead_ns
        if pending:
            old = [s for s in pending if s < stamp]
            for s in old:
                del pending[s]
            limit = self._limit
            far = [s for s in pending if s > limit] if limit is not None else []
            for s in far:
                del pending[s]
            if old or far:
                self._drop('incomplete', len(old) + len(far))
        return slot


class RejectionLog:
    """Counts rejected inputs per kind and logs them, throttled PER KIND: the first rejection of a kind is logged
    at once, later ones at most once per ``throttle_s`` of wall time, with the count so far. (rclpy's
    ``throttle_duration_sec`` throttles per call site: a second kind of bad input reaching the same call site
    within the interval would never be logged.) Kinds are a small fixed set chosen by the caller (field or
    reason names), so the dictionaries stay small. ``counts[kind]``: rejections, ``logged[kind]``: lines logged.
    """

    __slots__ = ('_warn', 'throttle_s', '_clock', 'counts', 'logged', '_last')

    def __init__(self, warn: Callable[[str], object], throttle_s: float = 5.0, clock: Callable[[], float] = None):
        import time
        self._warn = warn
        self.throttle_s = float(throttle_s)
        self._clock = clock if clock is not None else time.monotonic
        self.counts: dict[str, int] = {}
        self.logged: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def __call__(self, kind: str, detail: str, n: int = 1) -> bool:
        """Count ``n`` rejections of ``kind``; log ``detail`` if the kind's throttle allows. True if logged."""
        c = self.counts[kind] = self.counts.get(kind, 0) + n
        now = self._clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.throttle_s:
            return False
        self._last[kind] = now
        self.logged[kind] = self.logged.get(kind, 0) + 1
        self._warn(f'rejected {kind}: {detail} ({c} so far; logged at most every {self.throttle_s:g} s)')
        return True

    @property
    def total(self) -> int:
        return sum(self.counts.values())
