"""A node that is destroyed, or whose construction fails, leaves nothing behind in the process.

rcl keeps one /rosout publisher per node NAME in a process-wide map: while an earlier node of a name still exists
(destroyed in Python but kept alive by a reference cycle, or half built and held by a traceback), a new node of that
name logs through the old node's publisher -- into a shut-down context, i.e. nowhere. Seen in the full suite:
test_controller_death's /rosout capture of an in-process plant came back empty.
"""
from __future__ import annotations


import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from hev_plant_sim.node import PlantSimNode


def _logs_reach_rosout(ros) -> list[str]:
    got = []
    ros.node('lifetime_rosout').create_subscription(
        Log, '/rosout', lambda m: got.append(m.msg) if m.name == 'plant_sim' else None,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    plant = ros.node('plant_sim')
    ros.spin_until(lambda: plant.count_subscribers('/rosout') >= 1, 30.0, 'the /rosout subscription')
    n = 0

    def log_one():                  # one line per spin: the first ones may go before the reader has matched
        nonlocal n
        n += 1
        plant.get_logger().info(f'line {n}')
        return bool(got) or n >= 300
    ros.spin_until(log_one, 120.0, "the new plant_sim's log lines on /rosout")
    return got
    ros.spin_until(lambda: log_one() != [], 30.0, "the new plant_sim's log lines on /rosout", progress=lambda: n)
    return got


@pytest.fixture
def other_context():
    """Another context of this process that outlives the old node (the suite's session-wide contexts do)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=101)
    yield ctx
    ctx.try_shutdown()


def test_a_destroyed_node_with_trusted_inputs_leaves_its_name_free(ros, other_context):
    old = PlantSimNode(context=other_context)          # its torque-command input is a trusted (sender) input
    old.destroy_node()
    assert _logs_reach_rosout(ros)


def test_a_node_whose_construction_fails_is_destroyed_at_once(ros, other_context):
    with pytest.raises(ValueError, match='cannot read drive cycle') as failed:
        PlantSimNode(context=other_context, parameter_overrides=[Parameter('cycle', value='/nonexistent.csv')])
    assert failed.tb is not None                       # the traceback (and with it the half-built node) lives on
    assert _logs_reach_rosout(ros)
