"""Shared pieces of the integration tests: a recording monitor node, parameter overrides, start-up matching and a
bounded lockstep run. Every wait has a deadline (TimeoutError / assertion with the reason)."""
from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.parameter import Parameter

from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.qos import qos_for
from waits import spin_progress

#: topic -> reader of a received message into its record (scalars for the scalar topics)
READERS = {
    T.PEDAL: C.pedal_from_msg,
    T.ODOM: C.motion_from_msgs,
    T.ACCEL: lambda m: C.from_msg(T.ACCEL, m),
    T.BATTERY: C.battery_from_msg,
    T.POWERTRAIN: C.powertrain_from_msg,
    T.PLANT_DIAGNOSTICS: C.diagnostics_from_msg,
    T.TORQUE_CMD: C.command_from_msg,
    T.STYLE_ESTIMATE: C.style_estimate_from_msg,
    T.STYLE_LEVEL: lambda m: int(m.data),
    T.EQUIVALENCE_FACTOR: lambda m: float(m.data),
    T.MODE: lambda m: int(m.data),
}


def overrides(**kw) -> list:
    return [Parameter(k, value=v) for k, v in kw.items()]


class Monitor(Node):
    """Subscribes to contract topics and keeps every record in arrival order (``got[topic]``)."""

    def __init__(self, context, topics, name='it_monitor'):
        super().__init__(name, context=context)
        self.got = {t: [] for t in topics}
        self.subs = {t: self.create_subscription(T.spec(t).msg_class(), t,
                                                 lambda m, t=t: self.got[t].append(READERS[t](m)), qos_for(t))
                     for t in topics}

    def by_stamp(self, topic) -> dict:
        return {r.stamp_ns: r for r in self.got[topic]}


def wait_matched(ros, pubs_with_counts, timeout=20.0):
    """Spin (what is in the executor) until every publisher has at least the given number of matched
    subscriptions. ``pubs_with_counts``: list of (label, publisher, n)."""
    def missing():
        return [f'{lab} {p.get_subscription_count()}/{n}' for lab, p, n in pubs_with_counts
                if p.get_subscription_count() < n]
    try:
        ros.spin_until(lambda: not missing(), timeout, 'discovery')
    except TimeoutError as exc:
        raise TimeoutError(f'{exc}: unmatched {missing()}') from None


def run_plant(ros, plant, timeout, executor=None):
    """Add the (lockstep) plant to the executor, spin until it finishes; returns the wall time. Fails with the
    plant's own exit message if it ends with a non-zero code, or when it makes no step for ``timeout`` s (a
    loaded machine that is slow but advancing never fails: issue 14 case 10; conftest.PROGRESS_CAP caps it)."""
    ros.add(plant) if executor is None else executor.add_node(plant)
    ex = executor if executor is not None else ros.executor
    t0 = time.monotonic()
    try:
        spin_progress(lambda: ex.spin_once(timeout_sec=0.05), lambda: plant.exit_code is not None, timeout,
                      'plant_sim to finish', progress=lambda: plant.loop.k)
    except TimeoutError as exc:
        raise TimeoutError(f'{exc} (at step {plant.loop.k} of {plant.loop.n_steps})') from None
    wall = time.monotonic() - t0
    assert plant.exit_code == 0, f'plant_sim exit {plant.exit_code}: {plant.exit_message}'
    return wall


def spin_ex_until(ex, predicate, timeout, what, progress=None):
    """conftest.spin_progress on executor ``ex`` (``progress``: the timeout is then a stall timeout)."""
    spin_progress(lambda: ex.spin_once(timeout_sec=0.05), predicate, timeout, what, progress)


def stamps(records) -> list[int]:
    return [r.stamp_ns for r in records]


class LockstepGraph:
    """One set of fresh nodes on ``ros.context`` spun by its own executor (rclpy's EventsExecutor by default: the
    executor run_node uses, ~40 % cheaper per message than the wait-set executor), destroyed by ``close()``."""

    def __init__(self, ros, executor: str = 'events'):
        from rclpy.executors import SingleThreadedExecutor
        self.ros = ros
        if executor == 'events':
            from rclpy.experimental import EventsExecutor
            self.ex = EventsExecutor(context=ros.context)
        else:
            self.ex = SingleThreadedExecutor(context=ros.context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    def spin_until(self, predicate, timeout, what, progress=None):
        spin_ex_until(self.ex, predicate, timeout, what, progress)

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.01)

    def wait_matched(self, pubs_with_counts, timeout=20.0):
        def missing():
            return [f'{lab} {p.get_subscription_count()}/{n}' for lab, p, n in pubs_with_counts
                    if p.get_subscription_count() < n]
        try:
            self.spin_until(lambda: not missing(), timeout, 'discovery')
        except TimeoutError as exc:
            raise TimeoutError(f'{exc}: unmatched {missing()}') from None

    def run_plant(self, plant, timeout):
        self.nodes.append(plant)
        return run_plant(self.ros, plant, timeout, executor=self.ex)

    def close(self):
        for n in self.nodes:
            try:
                self.ex.remove_node(n)
            except Exception:       # noqa: BLE001 - already removed
                pass
            n.destroy_node()
        self.nodes = []
        self.ex.shutdown(timeout_sec=1.0)
