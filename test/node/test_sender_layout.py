"""hev_node_base.sender: the publisher GID of each message, read from rcl's rmw_message_info_t through ctypes, and the
check that refuses a layout it cannot read (never a misread identity)."""
from __future__ import annotations

import ctypes

import pytest

from hev_node_base import sender as S


def _buffer(identifier=0x1234, seq=1, intra=0, guard_ok=True, info_type=S.MessageInfo):
    buf = S._guarded(info_type)()
    ctypes.memset(ctypes.addressof(buf), S.GUARD, ctypes.sizeof(buf))
    buf.info.source_timestamp = buf.info.received_timestamp = 1
    buf.info.publication_sequence_number = seq
    buf.info.reception_sequence_number = 0
    buf.info.publisher_gid.implementation_identifier = identifier
    ctypes.memmove(buf.info.publisher_gid.data, b'G' * S.GID_SIZE, S.GID_SIZE)
    ctypes.c_uint8.from_address(ctypes.addressof(buf) + S.MessageInfo.from_intra_process.offset).value = intra
    if not guard_ok:
        buf.guard[3] = 0
    return buf


@pytest.mark.parametrize('kw, what', [
    ({}, None),
    ({'identifier': 0x9999}, 'not the rmw identifier pointer'),
    ({'guard_ok': False}, 'wrote past the end'),
    ({'intra': 7}, 'not a C bool'),
    ({'seq': 0}, 'publication_sequence_number is 0'),
])
def test_info_problem_names_each_layout_mismatch(kw, what):
    got = S.info_problem(_buffer(**kw), 0x1234)
    if what is None:
        assert got is None
    else:
        assert what in got and '\n' not in got


def test_the_layout_check_passes_and_the_gid_read_is_the_publishers(ros):
    from std_msgs.msg import Float64
    from rclpy.qos import QoSProfile
    node = ros.node('sender_layout_probe')
    S.check_layout(node)
    got = []
    sub = S.sender_subscription(node, 'sender_layout_x', Float64, QoSProfile(depth=10),
                                lambda raw, gid: got.append((raw, gid)))
    node.add_waitable(sub)
    pub = node.create_publisher(Float64, 'sender_layout_x', 10)
    for i in range(3):
        pub.publish(Float64(data=float(i)))
    ros.spin_until(lambda: len(got) == 3, what='3 messages through the sender subscription', progress=lambda: len(got))
    from rclpy.serialization import deserialize_message
    assert [deserialize_message(raw, Float64).data for raw, _ in got] == [0.0, 1.0, 2.0]
    gids = {bytes(i.endpoint_gid[:S.GID_SIZE]) for i in node.get_publishers_info_by_topic('sender_layout_x')}
    assert {g for _, g in got} == gids and len(gids) == 1
    assert sub.get_publisher_count() == 1
    node.remove_waitable(sub)


class _FieldInserted(ctypes.Structure):      # what a C struct with one more field before the GID would look like
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64), ('reception_sequence_number', ctypes.c_uint64),
                ('extra', ctypes.c_uint64), ('publisher_gid', S._Gid), ('from_intra_process', ctypes.c_bool)]


class _Shorter(ctypes.Structure):            # a declared struct smaller than rcl's: rcl writes past it
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publisher_gid', S._Gid), ('from_intra_process', ctypes.c_bool)]


@pytest.mark.parametrize('info_type', [_FieldInserted, _Shorter])
def test_a_layout_it_cannot_read_is_refused_with_one_line(ros, info_type):
    node = ros.node('sender_layout_bad')
    with pytest.raises(S.LayoutError) as exc:
        S.check_layout(node, info_type=info_type)
    msg = str(exc.value)
    assert '\n' not in msg and 'sender_layout_bad' in msg and 'trust_senders:=false' in msg, msg
