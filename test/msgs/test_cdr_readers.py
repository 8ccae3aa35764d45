"""The serialized-message readers of hev_msgs_py.cdr (BatteryState, JointState, DiagnosticArray, scalars) give exactly
the records of the hev_msgs_py.convert readers on the deserialized message — for random values, other frame ids,
extra keys and joints — and a malformed buffer is a ValueError, never a wrong record."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from hev_msgs_py import cdr
from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import BatterySample, PlantDiagnostics, PowertrainSample, TorqueCommand

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
f32 = st.floats(allow_nan=False, width=32)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
frame = st.text(alphabet='abcxyz_/', max_size=11)


def _same(a, b):
    """Records equal field by field, NaN equal to NaN."""
    assert type(a) is type(b)
    for f in a.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), f
        else:
            assert x == y and type(x) is type(y), (f, x, y)


@settings(max_examples=150, deadline=None)
@given(stamps, f32, f32, f32, f32, frame)
def test_battery(stamp, soc, volt, cur, cap, frame_id):
    m = C.fill_battery(T.spec(T.BATTERY).msg_class()(), BatterySample(stamp, soc, volt, cur, cap))
    m.header.frame_id = frame_id
    raw = serialize_message(m)
    _same(cdr.battery(raw), C.battery_from_msg(m))


@settings(max_examples=150, deadline=None)
@given(stamps, st.integers(1, 6), st.booleans(), floats, floats, floats, floats, floats, floats, frame,
       st.lists(st.sampled_from(['extra', 'joint_x']), max_size=2))
def test_powertrain_and_command(stamp, gear, on, es, et, ms, mt, ws, fb, frame_id, extra):
    m = C.fill_powertrain(T.spec(T.POWERTRAIN).msg_class()(), PowertrainSample(stamp, gear, on, es, et, ms, mt, ws, fb))
    m.header.frame_id = frame_id
    m.name = list(m.name) + extra                       # more joints than the contract's: still readable
    _same(cdr.powertrain(serialize_message(m)), C.powertrain_from_msg(m))
    c = C.fill_command(T.spec(T.TORQUE_CMD).msg_class()(), TorqueCommand(stamp, et, mt, fb, on))
    c.header.frame_id = frame_id
    _same(cdr.command(serialize_message(c)), C.command_from_msg(c))


@settings(max_examples=100, deadline=None)
@given(stamps, floats, floats, floats, floats, floats, st.integers(0, 7), st.integers(0, 255),
       st.dictionaries(st.sampled_from(['soc', 'x', 'long_key_name']), floats, max_size=3))
def test_diagnostics(stamp, fr, fg, pb, bf, be, mode, clipped, extra):
    rec = PlantDiagnostics(stamp, fr, fg, pb, bf, be, mode, clipped, extra)
    m = C.fill_diagnostics(T.spec(T.PLANT_DIAGNOSTICS).msg_class()(), rec)
    got, want = cdr.diagnostics(serialize_message(m)), C.diagnostics_from_msg(m)
    extra_got, extra_want = got.extra, want.extra
    got.extra = want.extra = {}
    _same(got, want)
    assert extra_got.keys() == extra_want.keys()
    assert all(extra_got[k] == extra_want[k] or (math.isnan(extra_got[k]) and math.isnan(extra_want[k]))
               for k in extra_got)


@given(floats, st.integers(0, 255))
def test_scalars(x, k):
    ef = serialize_message(C.scalar_msg(T.EQUIVALENCE_FACTOR, 0.0).__class__(data=x))
    got = cdr.float64(ef)
    assert got == x or (math.isnan(got) and math.isnan(x))
    assert cdr.uint8(serialize_message(C.scalar_msg(T.MODE, k))) == k


def test_malformed_buffers_are_value_errors():
    m = C.fill_command(T.spec(T.TORQUE_CMD).msg_class()(), TorqueCommand(5, 1.0, 2.0, 3.0, True))
    raw = serialize_message(m)
    for cut in (3, 10, 20, len(raw) // 2, len(raw) - 9):
        with pytest.raises(ValueError):
            cdr.command(raw[:cut])
    wrong = T.spec(T.TORQUE_CMD).msg_class()()
    wrong.name, wrong.position, wrong.effort = ['a', 'b', 'c'], [0.0] * 3, [0.0] * 3
    with pytest.raises(C.ContractError, match='must start with'):
        cdr.command(serialize_message(wrong))
    d = C.fill_diagnostics(T.spec(T.PLANT_DIAGNOSTICS).msg_class()(), PlantDiagnostics(1, 0, 0, 0, 0, 0, 0))
    d.status[0].values = d.status[0].values[:3]
    with pytest.raises(C.ContractError, match='missing keys'):
        cdr.diagnostics(serialize_message(d))
    with pytest.raises(ValueError):
        cdr.uint8(b'\x00\x01')
    bat = serialize_message(C.fill_battery(T.spec(T.BATTERY).msg_class()(), BatterySample(1, 0.5, 600.0, 1.0, 60.0)))
    with pytest.raises(ValueError):
        cdr.battery(bat[:30])


def test_nonfinite_gear_option():
    m = C.fill_powertrain(T.spec(T.POWERTRAIN).msg_class()(), PowertrainSample(1, 2, True, 1, 2, 3, 4, 5, 6))
    m.position = [1.0, 0.0, 0.0, math.nan]
    raw = serialize_message(m)
    with pytest.raises(ValueError):
        cdr.powertrain(raw)
    assert cdr.powertrain(raw, nonfinite_gear=0.0).gear == 0
