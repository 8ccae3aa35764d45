"""A hostile publisher on the domain (run as its own process by test_recorder_hostile.py): payloads that are valid
messages with stamps no MCAP time can hold, and raw bytes that are no message at all, on contract topics, then a
valid message on each. Prints one JSON line {topic: [payload sizes sent, in order]} and exits 0 (DDS pads a payload to a multiple of 4
bytes on the way).

    python hostile_bag_publisher.py [--wait-s 60]

Waits until every publisher is matched by a subscriber (the recorder) before sending, and after sending until
every sample is acknowledged (reliable topics).
"""
import argparse
import json
import os
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import serialize_message

from hev_msgs_py import topics as T
from hev_msgs_py.qos import qos_for


def joy(sec, nanosec, axes=(0.3, 0.0)):
    from sensor_msgs.msg import Joy
    m = Joy()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    m.axes = [float(a) for a in axes]
    m.buttons = [0]
    return serialize_message(m)


def plan():
    """{topic: [payload bytes, ...]}: the attack, then one valid message per topic."""
    rnd = os.urandom
    odom = T.spec(T.ODOM).msg_class()()
    odom.header.stamp.sec = 5
    return {
        T.PEDAL: [joy(-1, 0),                          # the case 1: struct.pack('<Q', negative) in the old recorder
                  joy(-2 ** 31, 999_999_999),          # the most negative Time
                  joy(2 ** 31 - 1, 2 ** 32 - 1),       # the largest Time (fits uint64: recorded as is)
                  joy(3, 0, axes=(0.5,)),              # valid CDR, one axis (a malformed pedal for the readers)
                  joy(4, 0)],                          # valid
        # (no 0-byte payload: Fast DDS sends it but never delivers it, and the reliable writer then holds every
        # later sample of the topic back: an attack on DDS, not on the recorder)
        T.ODOM: [b'\x00', b'\x00\x01\x00\x00', bytes(11),                # shorter than header + stamp
                 b'\xff' * 64, rnd(64),                             # garbage (odd encapsulation id: big endian)
                 rnd(60_000), rnd(2_000_000),                       # large garbage (2 MB: more than a chunk)
                 serialize_message(odom)],                          # valid
        T.MODE: [rnd(5), serialize_message(T.spec(T.MODE).msg_class()(data=3))],   # unstamped topic; a bounded
                                                                    # type: DDS refuses payloads beyond its size
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--wait-s', type=float, default=60.0)
    args = ap.parse_args()
    rclpy.init()
    node = Node('hostile_bag_publisher')
    payloads = plan()
    pubs = {t: node.create_publisher(T.spec(t).msg_class(), t, qos_for(t)) for t in payloads}
    deadline = time.monotonic() + args.wait_s
    while any(p.get_subscription_count() < 1 for p in pubs.values()):
        if time.monotonic() > deadline:
            print('hostile_bag_publisher: no subscriber matched', file=sys.stderr)
            return 1
        time.sleep(0.05)
    sent = {}
    refused = []
    for t, items in payloads.items():
        sent[t] = []
        for data in items:
            try:
                pubs[t].publish(data)          # bytes: published as the serialized message, unchanged
            except Exception as exc:  # noqa: BLE001 - e.g. "cannot publish data": too large for the writer
                refused.append(f'{t} {len(data)} B: {exc}')
                continue
            sent[t].append(len(data))
    if refused:
        print('hostile_bag_publisher: refused by the middleware (not sent): ' + '; '.join(refused), file=sys.stderr)
    for p in pubs.values():
        if not p.wait_for_all_acked(Duration(seconds=30)):
            print('hostile_bag_publisher: not acknowledged', file=sys.stderr)
            return 1
    print(json.dumps(sent), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
