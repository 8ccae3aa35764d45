"""Serialized (CDR) messages of the hot topics, written from the records without building message objects.

``Publisher.publish(bytes)`` hands ready CDR bytes to the middleware (rclpy calls ``publish_raw``), skipping the
rosidl Python -> C conversion and the rmw serialization of a message object. Measured here
(``benchmarks/bench_publish.py``, process CPU of the publisher with one matched subscriber in another process,
PYTHONOPTIMIZE=1 as the graph runs): ~25-45 us per ``publish(msg)`` (+ 1-2 us ``fill_*``, 12 us for the
diagnostics) against ~15-25 us per ``publish(bytes)`` (+ ~1 us per writer, 7 us for the diagnostics); per lockstep
step the plant's seven publishes take ~130-190 us of CPU instead of ~230-340 us.

Each writer lays its message out once, at construction, in the contract's fixed layout (frame ids, joint names,
array lengths are constants of the contract, so every variable field sits at a known offset), and per message
patches the variable fields into its template with ``struct.pack_into`` and returns a ``bytes`` copy (rclpy takes
only ``bytes`` as serialized data). DiagnosticArray, whose value strings vary in length, is assembled from
precomputed pieces. A writer is not thread-safe (one template buffer); each node publishes from one thread.

The bytes are those that ``publish(msg)`` of the message filled with ``hev_msgs_py.convert.fill_*`` puts on the
wire, with alignment padding zero (the rmw does not initialise padding: it holds whatever the buffer held). They
equal ``rclpy.serialization.serialize_message`` of that message outside the padding, up to its length:
serialize_message returns its size estimate, which can exceed the data (UInt8 comes back as 8 bytes instead of 5,
the torque command's JointState, whose velocity is empty, 8 bytes longer), while the wire form, and this one, end
with the data. test/msgs/test_cdr_write.py proves all of it against rclpy's serializer, deserializer and Fast DDS.

Format: little-endian plain CDR (XCDR1, encapsulation 0x0001, options 0), what rmw_fastrtps uses; alignment is
relative to the payload start (after the 4-byte encapsulation header), 8 bytes for float64.

No rclpy or message import here: pure Python + struct.
"""
from __future__ import annotations

import math
import os
import struct

from . import topics as T
from .data import NS_PER_S

#: Environment variable: set to 0 to make the nodes publish message objects again (the slower path, for
#: comparison or in case a middleware ever rejects the bytes); anything else or unset = publish CDR bytes.
ENV_CDR_PUBLISH = 'HEV_CDR_PUBLISH'

ENCAPSULATION = b'\x00\x01\x00\x00'         # CDR_LE, options 0 (what rmw_fastrtps writes)

_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_U32 = struct.Struct('<I')

# sensor_msgs/BatteryState constants (share/sensor_msgs/msg/BatteryState.msg; the test checks them against the class)
_POWER_SUPPLY_STATUS_CHARGING = 1
_POWER_SUPPLY_STATUS_DISCHARGING = 2
_POWER_SUPPLY_STATUS_NOT_CHARGING = 3
_POWER_SUPPLY_TECHNOLOGY_LION = 2
# diagnostic_msgs/DiagnosticStatus levels (share/diagnostic_msgs/msg/DiagnosticStatus.msg)
_DIAG_OK = 0
_DIAG_WARN = 1


def enabled() -> bool:
    """Whether the nodes should publish CDR bytes (see ENV_CDR_PUBLISH)."""
    return os.environ.get(ENV_CDR_PUBLISH, '1').strip() != '0'


def _stamp(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) as convert.time_msg splits it (floor division: nanosec in [0, 1e9))."""
    return divmod(int(stamp_ns), NS_PER_S)


class CdrBuilder:
    """Appends plain little-endian CDR to a buffer that starts with the encapsulation header; padding is zero.

    Every method returns the buffer offset of what it wrote (after alignment), so a writer can note where its
    variable fields are."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION)

    def align(self, k: int) -> None:
        self.buf += bytes(-(len(self.buf) - 4) % k)

    def prim(self, fmt: str, value) -> int:
        s = struct.Struct('<' + fmt)
        self.align(s.size)
        off = len(self.buf)
        self.buf += s.pack(value)
        return off

    def u32(self, n: int) -> int:
        return self.prim('I', n)

    def string(self, s: str) -> int:
        b = s.encode('utf-8')
        off = self.u32(len(b) + 1)              # CDR strings: length including the terminating NUL
        self.buf += b + b'\x00'
        return off

    def seq(self, fmt: str, values) -> list[int]:
        """A sequence of primitives; returns the offsets of its elements."""
        self.u32(len(values))
        return [self.prim(fmt, v) for v in values]

    def header(self, frame_id: str) -> int:
        """std_msgs/Header (stamp 0); returns the stamp's offset."""
        off = self.prim('i', 0)
        self.prim('I', 0)
        self.string(frame_id)
        return off

    def zeros(self, fmt: str, n: int) -> int:
        """n primitives of value 0 (fixed arrays, or fields left at their defaults); returns the first offset."""
        first = self.prim(fmt, 0)
        for _ in range(n - 1):
            self.prim(fmt, 0)
        return first


class _Template:
    """A bytearray template whose variable fields are patched in place; write() returns a bytes copy."""

    def __init__(self, b: CdrBuilder):
        self.buf = b.buf


# --- sensor_msgs/Joy (pedal) --------------------------------------------------------------------------------
class PedalWriter(_Template):
    """Joy: header (frame_id ''), axes [throttle, brake] (float32), buttons [style_truth] (int32), as fill_pedal."""

    def __init__(self):
        b = CdrBuilder()
        self._o_stamp = b.header('')
        self._o_axes = b.seq('f', (0.0, 0.0))[0]    # axes[0], axes[1]: two adjacent float32 (one struct)
        self._o_btn = b.seq('i', (0,))[0]
        super().__init__(b)
        self._axes = struct.Struct('<ff')
        self._btn = struct.Struct('<i')

    def write(self, r) -> bytes:
        buf = self.buf
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        self._axes.pack_into(buf, self._o_axes, r.throttle, r.brake)
        self._btn.pack_into(buf, self._o_btn, int(r.style_truth))
        return bytes(buf)


# --- nav_msgs/Odometry ----------------------------------------------------------------------------------------
class OdomWriter(_Template):
    """Odometry: header frame 'route', child 'base_link', pose.pose.position.x = distance, twist.twist.linear.x =
    speed; everything else at its default (orientation w = 1, covariances 0), as fill_odom on a fresh message."""

    def __init__(self):
        b = CdrBuilder()
        self._o_stamp = b.header(T.FRAME_ROUTE)
        b.string(T.FRAME_VEHICLE)
        self._o_dist = b.zeros('d', 3)                  # pose.pose.position x, y, z
        b.zeros('d', 3)                                 # orientation x, y, z
        b.prim('d', 1.0)                                # orientation w (geometry_msgs/Quaternion default)
        b.zeros('d', 36)                                # pose.covariance
        self._o_speed = b.zeros('d', 3)                 # twist.twist.linear
        b.zeros('d', 3 + 36)                            # twist.twist.angular, twist.covariance
        super().__init__(b)

    def write(self, r) -> bytes:
        buf = self.buf
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        _F64.pack_into(buf, self._o_dist, r.distance)
        _F64.pack_into(buf, self._o_speed, r.speed)
        return bytes(buf)


# --- geometry_msgs/AccelStamped -------------------------------------------------------------------------------
class AccelWriter(_Template):
    """AccelStamped: header frame 'base_link', accel.linear.x = accel, as fill_accel."""

    def __init__(self):
        b = CdrBuilder()
        self._o_stamp = b.header(T.FRAME_VEHICLE)
        self._o_acc = b.zeros('d', 6)
        super().__init__(b)

    def write(self, r) -> bytes:
        buf = self.buf
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        _F64.pack_into(buf, self._o_acc, r.accel)
        return bytes(buf)


# --- sensor_msgs/BatteryState ---------------------------------------------------------------------------------
class BatteryWriter(_Template):
    """BatteryState as fill_battery: float32 voltage, temperature (0), current = -current (REP: negative while
    discharging), charge = soc * capacity (NaN if the capacity is not finite), capacity, design_capacity,
    percentage = soc; status from the current's sign, health 0, technology LION, present; empty cell arrays and
    strings."""

    def __init__(self):
        b = CdrBuilder()
        self._o_stamp = b.header('')
        self._o_f32 = b.zeros('f', 7)                   # voltage .. percentage: 7 adjacent float32
        self._o_status = b.prim('B', 0)                 # power_supply_status, then health, technology, present
        b.prim('B', 0)
        b.prim('B', _POWER_SUPPLY_TECHNOLOGY_LION)
        b.prim('?', True)
        b.seq('f', ())
        b.seq('f', ())
        b.string('')
        b.string('')
        super().__init__(b)
        self._f32x7 = struct.Struct('<7f')
        self._u8 = struct.Struct('<B')

    def write(self, r) -> bytes:
        buf = self.buf
        cap = r.capacity_ah
        charge = r.soc * cap if math.isfinite(cap) else math.nan
        cur = r.current
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        self._f32x7.pack_into(buf, self._o_f32, r.voltage, 0.0, -cur, charge, cap, cap, r.soc)
        self._u8.pack_into(buf, self._o_status, _POWER_SUPPLY_STATUS_DISCHARGING if cur > 0 else
                           _POWER_SUPPLY_STATUS_CHARGING if cur < 0 else _POWER_SUPPLY_STATUS_NOT_CHARGING)
        return bytes(buf)


# --- sensor_msgs/JointState: powertrain state and torque command -----------------------------------------------
def _joint_state(names, n_pos, n_vel, n_eff):
    b = CdrBuilder()
    o_stamp = b.header('')
    b.u32(len(names))
    for nm in names:
        b.string(nm)
    offs = []
    for n in (n_pos, n_vel, n_eff):
        b.u32(n)
        offs.append(b.zeros('d', n) if n else None)
    return b, o_stamp, offs


class PowertrainWriter(_Template):
    """JointState as fill_powertrain: joints engine, motor, friction_brake, gearbox; position [engine on 1/0, 0, 0,
    gear], velocity [engine, motor, wheel, motor (gearbox input)], effort [engine, motor, friction brake,
    engine + motor]. The three float64[4] arrays are each 4 adjacent doubles."""

    def __init__(self):
        b, self._o_stamp, (self._o_pos, self._o_vel, self._o_eff) = _joint_state(T.POWERTRAIN_JOINTS, 4, 4, 4)
        super().__init__(b)
        self._d4 = struct.Struct('<4d')

    def write(self, r) -> bytes:
        buf = self.buf
        d4 = self._d4
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        d4.pack_into(buf, self._o_pos, 1.0 if r.engine_on else 0.0, 0.0, 0.0, float(r.gear))
        d4.pack_into(buf, self._o_vel, r.engine_speed, r.motor_speed, r.wheel_speed, r.motor_speed)
        d4.pack_into(buf, self._o_eff, r.engine_torque, r.motor_torque, r.friction_brake_torque,
                     r.engine_torque + r.motor_torque)
        return bytes(buf)


class CommandWriter(_Template):
    """JointState as fill_command: joints engine, motor, friction_brake; position [engine on 1/0, 0, 0], velocity
    [], effort [engine, motor, friction brake]."""

    def __init__(self):
        b, self._o_stamp, (self._o_pos, _none, self._o_eff) = _joint_state(T.COMMAND_JOINTS, 3, 0, 3)
        super().__init__(b)
        self._d3 = struct.Struct('<3d')

    def write(self, r) -> bytes:
        buf = self.buf
        _STAMP.pack_into(buf, self._o_stamp, *_stamp(r.stamp_ns))
        _F64.pack_into(buf, self._o_pos, 1.0 if r.engine_on else 0.0)
        self._d3.pack_into(buf, self._o_eff, r.engine_torque, r.motor_torque, r.friction_brake_torque)
        return bytes(buf)


# --- scalars and /clock ---------------------------------------------------------------------------------------
class ClockWriter(_Template):
    """rosgraph_msgs/Clock of a stamp in ns, as convert.clock_msg."""

    def __init__(self):
        b = CdrBuilder()
        self._o = b.prim('i', 0)
        b.prim('I', 0)
        super().__init__(b)

    def write(self, stamp_ns: int) -> bytes:
        _STAMP.pack_into(self.buf, self._o, *_stamp(stamp_ns))
        return bytes(self.buf)


class Float64Writer:
    """std_msgs/Float64 (the controller's equivalence factor)."""

    _S = struct.Struct('<4sd')                          # the double sits at payload offset 0: no padding

    def write(self, value: float) -> bytes:
        return self._S.pack(ENCAPSULATION, float(value))


class UInt8Writer:
    """std_msgs/UInt8 (the controller's mode): 5 bytes, unpadded as publish(msg) sends it."""

    def __init__(self):
        self._cache = {}

    def write(self, value: int) -> bytes:
        v = int(value)
        b = self._cache.get(v)
        if b is None:
            if not 0 <= v <= 255:
                raise ValueError(f'std_msgs/UInt8: {v} is outside 0..255')
            b = self._cache[v] = ENCAPSULATION + bytes((v,))
        return b


# --- diagnostic_msgs/DiagnosticArray (plant diagnostics) ------------------------------------------------------
def _pad_len(n: int) -> int:
    """Bytes of padding after n bytes that started 4-aligned, to the next 4-aligned offset."""
    return -n % 4


def _pad(n: int) -> bytes:
    return bytes(_pad_len(n))


class DiagnosticsWriter:
    """DiagnosticArray as fill_diagnostics: one status (name plant_sim, hardware_id hev_plant_sim, level WARN and
    message 'command clipped' if any clip flag, else OK / 'ok'), values: the record's fields in
    convert._DIAG_KEYS order (repr of the float: its shortest exact decimal form; mode and clipped as integers),
    then the extras sorted by key.

    The value strings vary in length, so the message is assembled from pieces: after the header (frame_id '', 16
    bytes) every string begins 4-aligned, and the padding after a string depends only on its own length, so each
    key's bytes (length, text, NUL, padding) are a constant; a value is its length, its text and a tail (NUL +
    padding) chosen by its length mod 4. Nothing follows the last value: it ends at its NUL (as the rmw ends it)."""

    _MAX_CACHED_KEYS = 64       # extras' key blocks are cached; the plant has one extra ('soc'), 64 is ample

    def __init__(self):
        import operator

        from .convert import _DIAG_KEYS          # the key order is convert's (one source of truth)
        self._keys = tuple(_DIAG_KEYS)
        ints = ('mode', 'clipped')                # written as integers by fill_diagnostics
        self._is_int = tuple(k in ints for k in self._keys)
        self._get = operator.attrgetter(*self._keys)
        b = CdrBuilder()
        b.header('')
        b.u32(1)                                        # status: one DiagnosticStatus
        self._o_level = b.prim('B', 0)
        self._head = bytes(b.buf)                       # up to and including level (stamp, level patched)
        pad = bytes(-(len(self._head) - 4) % 4)         # level ends at payload offset 17: 3 bytes to the name
        name, hw = self._str('plant_sim'), self._str('hev_plant_sim')
        self._pre = (pad + name + self._str('ok') + hw, pad + name + self._str('command clipped') + hw)
        self._key_blocks = tuple(self._str(k) for k in self._keys)
        self._extra_blocks: dict[str, bytes] = {}

    @staticmethod
    def _str(s: str) -> bytes:
        """A CDR string starting 4-aligned, with the padding that brings the next field to a 4-aligned offset."""
        b = s.encode('utf-8') + b'\x00'
        return _U32.pack(len(b)) + b + _pad(len(b))

    def _extra_key(self, k: str) -> bytes:
        kb = self._extra_blocks.get(k)
        if kb is None:
            kb = self._str(k)
            if len(self._extra_blocks) < self._MAX_CACHED_KEYS:
                self._extra_blocks[k] = kb
        return kb

    def write(self, r) -> bytes:
        head = bytearray(self._head)
        _STAMP.pack_into(head, 4, *_stamp(r.stamp_ns))
        clipped = r.clipped
        head[self._o_level] = _DIAG_WARN if clipped else _DIAG_OK
        extra = r.extra
        L, tail = _U32_SMALL, _TAIL
        parts = [head, self._pre[1 if clipped else 0], _u32(len(self._keys) + len(extra))]
        app = parts.append
        for kb, v, is_int in zip(self._key_blocks, self._get(r), self._is_int):
            b = (str(int(v)) if is_int else repr(float(v))).encode()
            n = len(b)
            app(kb)
            app(L[n + 1] if n < 255 else _U32.pack(n + 1))
            app(b)
            app(tail[n & 3])
        for k in sorted(extra):
            b = repr(float(extra[k])).encode()
            n = len(b)
            app(self._extra_blocks.get(k) or self._extra_key(k))
            app(L[n + 1] if n < 255 else _U32.pack(n + 1))
            app(b)
            app(tail[n & 3])
        parts[-1] = b'\x00'                             # the last value: its NUL, no padding after it
        return b''.join(parts)


# a string's tail after n bytes of text: its NUL, then padding to the next 4-aligned offset
_TAIL = tuple(b'\x00' + bytes(-(n + 1) % 4) for n in range(4))
_U32_SMALL = tuple(_U32.pack(n) for n in range(256))    # string lengths here are < 30: a table, not a pack call


def _u32(n: int) -> bytes:
    return _U32_SMALL[n] if n < 256 else _U32.pack(n)


def plant_writers() -> dict:
    """topic -> writer for everything plant_sim publishes per step (write() takes the Observation's record;
    /clock's takes the stamp)."""
    return {T.PEDAL: PedalWriter(), T.ODOM: OdomWriter(), T.BATTERY: BatteryWriter(),
            T.POWERTRAIN: PowertrainWriter(), T.ACCEL: AccelWriter(), T.PLANT_DIAGNOSTICS: DiagnosticsWriter(),
            T.CLOCK: ClockWriter()}


def controller_writers() -> dict:
    """topic -> writer for everything ecms_controller publishes per step."""
    return {T.TORQUE_CMD: CommandWriter(), T.EQUIVALENCE_FACTOR: Float64Writer(), T.MODE: UInt8Writer()}
