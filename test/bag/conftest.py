"""Fixtures for hev_bag_tools tests.

- one private ROS_DOMAIN_ID for these tests (``session_domain_id`` of test/conftest.py, or ``--ros-domain-id``),
  given explicitly to every rclpy context and child process (the process's environment is never changed)
- ``ros_context``: a fresh rclpy Context per test on that domain, shut down afterwards
- ``spin_until``: spin an executor until a predicate holds or a deadline passes
- ``procs``: start child processes (whole environment + the domain id, own session) and always reap them
"""
import os
import signal
import subprocess
import time

import pytest

@pytest.fixture
def ros_context(session_domain_id):
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=session_domain_id)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, predicate, timeout_s):
    """Spin ``executor`` until ``predicate()`` is true (returns True) or ``timeout_s`` passes (False)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


@pytest.fixture
def spin():
    return spin_until


class Procs:
    def __init__(self, tmp_path, domain_id):
        self.tmp = tmp_path
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        self.items = []

    def use_domain(self, domain_id: int):
        """Start the next children on another ROS_DOMAIN_ID."""
        self.env['ROS_DOMAIN_ID'] = str(domain_id)

    def start(self, args, name='child'):
        out = open(self.tmp / f'{name}.out', 'w+')
        p = subprocess.Popen(list(args), env=self.env, stdout=out, stderr=subprocess.STDOUT,
                             start_new_session=True)
        p.log = out
        p.log_path = self.tmp / f'{name}.out'
        self.items.append(p)
        return p

    @staticmethod
    def output(p):
        p.log.flush()
        return p.log_path.read_text()

    def cleanup(self):
        for p in self.items:
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
            p.log.close()


@pytest.fixture
def procs(tmp_path, session_domain_id):
    ps = Procs(tmp_path, session_domain_id)
    try:
        yield ps
    finally:
        ps.cleanup()
