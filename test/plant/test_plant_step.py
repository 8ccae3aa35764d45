"""Plant step against hand-computed values (synthetic vehicle of conftest.py: flat maps)."""
import math

import pytest
from plant_helpers import AUX_W, ETA, FINAL, FUEL_IDLE, FUEL_PER_NM, OCV, R_INT, R_WHEEL, RATIOS, make_vehicle, rpm

from hev_msgs_py.data import MODE_NAMES
from hev_msgs_py.data import OperatingMode as OM
from hev_plant_sim import plant as P
from hev_plant_sim.plant import BatteryLimitError, Plant, PlantCommand

M, G, F, DELTA = 18000.0, 9.81, 0.01, 1.04
AERO = 0.5 * 1.2 * 0.65 * 6.73        # 1/2 rho Cd A
Q = 70.0 * 3600.0
DT = 0.02


def resist(v):
    return M * G * F + AERO * v * v


def rint_current(p):
    return (OCV - math.sqrt(OCV * OCV - 4.0 * R_INT * p)) / (2.0 * R_INT)


def test_one_step_acceleration_from_known_torque(vehicle):
    # 36 km/h in 4th gear, engine 400 N·m + motor 100 N·m at the gearbox input; Table I body
    p = Plant(vehicle, dt=DT, soc0=0.6)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(400.0, 100.0, 0.0, True), throttle=0.3)
    f_wheel = 500.0 * ETA * RATIOS[3] * FINAL / R_WHEEL           # Eq. 1 / Eq. 13
    a = (f_wheel - resist(10.0)) / (DELTA * M)                     # Eq. 3
    assert out.accel == pytest.approx(a, rel=1e-12)
    assert a == pytest.approx(0.2524, abs=1e-4)                    # by hand: (6754.0 - 2028.3) / 18720
    assert out.speed == pytest.approx(10.0 + a * DT, rel=1e-12)
    assert out.distance == pytest.approx((10.0 + 0.5 * a * DT) * DT, rel=1e-12)
    n = rpm(10.0, 4)                                               # Eq. 14: 1402.1 rpm
    assert n == pytest.approx(1402.1, abs=0.05)
    assert out.n_engine == pytest.approx(n) and out.n_motor == pytest.approx(n)
    assert out.fuel_rate_gps == pytest.approx(FUEL_IDLE + FUEL_PER_NM * 400.0)   # 4.5 g/s
    assert out.mode == OM.HYBRID and out.clip_flags == 0 and out.gear == 4


def test_regenerative_torque_uses_reverse_driveline_efficiency(vehicle):
    p = Plant(vehicle)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, -300.0, 0.0, False))
    f_wheel = -300.0 * RATIOS[3] * FINAL / ETA / R_WHEEL          # reverse power flow: / eta
    assert out.accel == pytest.approx((f_wheel - resist(10.0)) / (DELTA * M), rel=1e-12)
    assert out.mode == OM.REGEN_BRAKING
    assert out.battery_power == pytest.approx(-300.0 * rpm(10.0, 4) * math.pi / 30.0 * 0.9 + AUX_W)


def test_rint_battery_step_in_the_plant(vehicle):
    p = Plant(vehicle, dt=DT, soc0=0.6)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, 200.0, 0.0, False))
    p_m = 200.0 * rpm(10.0, 4) * math.pi / 30.0 / 0.9             # Eq. 8 motoring, eta 0.9
    p_b = p_m + AUX_W
    i = rint_current(p_b)                                          # Eq. 10
    assert out.motor_elec_power == pytest.approx(p_m, rel=1e-9)
    assert out.battery_power == pytest.approx(p_b, rel=1e-9)
    assert out.battery_current == pytest.approx(i, rel=1e-9)
    assert i == pytest.approx(p_b / OCV, rel=0.01)                 # ~ 53 A
    assert out.battery_voltage == pytest.approx(OCV - R_INT * i, rel=1e-12)
    assert out.soc == pytest.approx(0.6 - i * DT / Q, rel=1e-12)   # Eq. 9
    assert out.mode == OM.PURE_ELECTRIC
    st = p.state
    assert st.soc == out.soc and st.battery_current == out.battery_current


def test_braking_energy_accounting_to_standstill(vehicle):
    v0 = 12.0
    p = Plant(vehicle, dt=DT)
    p.reset(speed=v0, gear=4)
    tb = 6000.0                                  # N·m at the wheels: 10.5 kN, ~0.67 m/s^2
    x_prev, v_prev, resist_work, n = 0.0, v0, 0.0, 0
    out = None
    while n < 10000:
        out = p.step(PlantCommand(0.0, 0.0, tb, False))
        ds = out.distance - x_prev
        resist_work += resist(v_prev) * ds       # road load evaluated at the start of the step
        x_prev, v_prev, n = out.distance, out.speed, n + 1
        if out.speed == 0.0:
            break
    assert out.speed == 0.0 and out.accel < 0.0
    ke = 0.5 * DELTA * M * v0 * v0               # Eq. 3 inertia incl. rotating masses
    # semi-implicit scheme: the kinetic energy lost equals the work of the forces exactly
    assert out.mech_brake_energy == pytest.approx(ke - resist_work, rel=1e-9)
    assert p.energy['friction_brake_j'] == pytest.approx(out.mech_brake_energy)
    # every step but the last one brakes with the full commanded force
    assert out.mech_brake_force <= tb / R_WHEEL
    # standstill: the brake holds, the speed stays 0, no further energy
    e = out.mech_brake_energy
    for _ in range(10):
        out = p.step(PlantCommand(0.0, 0.0, tb, False))
    assert out.speed == 0.0 and out.accel == 0.0 and out.mech_brake_energy == e
    assert out.mech_brake_force == 0.0 and out.mode == OM.IDLE


def test_speed_never_negative_and_stopping_step_force():
    veh = make_vehicle(grade_rad=0.0)
    p = Plant(veh, dt=DT)
    p.reset(speed=0.05, gear=2)
    out = p.step(PlantCommand(0.0, 0.0, 50000.0, False))
    assert out.speed == 0.0
    assert out.accel == pytest.approx(-0.05 / DT)
    # the friction force that actually acted is what stops the bus exactly (less than commanded)
    f_needed = DELTA * M * 0.05 / DT - resist(0.05)
    assert out.mech_brake_force == pytest.approx(f_needed, rel=1e-9)
    assert out.mech_brake_energy == pytest.approx(f_needed * 0.5 * 0.05 * DT, rel=1e-9)


def test_downhill_standstill_is_held_by_brakes():
    veh = make_vehicle(grade_rad=-0.05)
    p = Plant(veh)
    for _ in range(5):
        out = p.step(PlantCommand(0.0, 0.0, 0.0, False))
        assert out.speed >= 0.0
    # no brake, 5 % downhill: gravity overcomes rolling resistance, the bus rolls forward
    assert out.speed > 0.0


def test_launch_with_slipping_clutch(vehicle):
    p = Plant(vehicle)
    out = p.step(PlantCommand(300.0, 0.0, 0.0, True), throttle=0.4)
    assert out.clutch_slip and out.n_engine == 800.0 and out.n_motor == 0.0
    a = (300.0 * ETA * RATIOS[1] * FINAL / R_WHEEL - M * G * F) / (DELTA * M)
    assert out.accel == pytest.approx(a, rel=1e-12)
    assert out.fuel_rate_gps == pytest.approx(FUEL_IDLE + FUEL_PER_NM * 300.0)
    assert out.engine_starts == 1 and out.mode == OM.ENGINE_ONLY
    # below the idle-equivalent speed the idling engine cannot drag the bus
    out = p.step(PlantCommand(-100.0, 0.0, 0.0, True))
    assert out.t_engine == 0.0 and out.clip_flags & P.CLIP_ENGINE_MIN


def test_fuel_idle_and_off(vehicle):
    p = Plant(vehicle)
    out = p.step(PlantCommand(0.0, 0.0, 1000.0, True))
    assert out.fuel_rate_gps == pytest.approx(FUEL_IDLE) and out.fuel_g == pytest.approx(FUEL_IDLE * DT)
    assert out.speed == 0.0 and out.mode == OM.IDLE
    out = p.step(PlantCommand(0.0, 0.0, 1000.0, False))
    assert out.fuel_rate_gps == 0.0 and out.n_engine == 0.0


@pytest.mark.parametrize('cmd, flag, field, value', [
    (PlantCommand(1000.0, 0.0, 0.0, True), P.CLIP_ENGINE_MAX, 't_engine', 600.0),
    (PlantCommand(-500.0, 0.0, 0.0, True), P.CLIP_ENGINE_MIN, 't_engine', -40.0),
    (PlantCommand(200.0, 0.0, 0.0, False), P.CLIP_ENGINE_OFF_TORQUE, 't_engine', 0.0),
    (PlantCommand(0.0, 900.0, 0.0, False), P.CLIP_MOTOR_MOTORING, 't_motor', 650.0),
    (PlantCommand(0.0, -900.0, 0.0, False), P.CLIP_MOTOR_GENERATING, 't_motor', -780.0),
    (PlantCommand(0.0, float('nan'), 0.0, False), P.CLIP_NAN, 't_motor', 0.0),
    (PlantCommand(float('inf'), 0.0, 0.0, True), P.CLIP_NAN, 't_engine', 0.0),
    (PlantCommand(0.0, 0.0, -300.0, False), P.CLIP_BRAKE_NEGATIVE, 't_friction_brake_wheel', 0.0),
])
def test_clips_are_reported(vehicle, cmd, flag, field, value):
    p = Plant(vehicle)
    p.reset(speed=10.0, gear=4)        # 1402 rpm: engine and motor limits are the flat ones
    out = p.step(cmd)
    assert out.clip_flags & flag, P.describe_clip_flags(out.clip_flags)
    assert getattr(out, field) == pytest.approx(value)
    name = P.CLIP_NAMES[flag]
    assert p.clip_counts[name] == 1
    assert name in P.describe_clip_flags(out.clip_flags)


def test_motor_overload_is_allowed_and_reported(vehicle):
    p = Plant(vehicle)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, -700.0, 0.0, False))   # within 1.2 x 650
    assert out.t_motor == -700.0
    assert out.clip_flags == P.MOTOR_OVERLOAD


def test_battery_discharge_limit_reduces_motor_torque():
    veh = make_vehicle(i_max_discharge=100.0)
    p_max = OCV * 100.0 - R_INT * 100.0 ** 2          # 64 kW at the terminals
    p = Plant(veh)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, 650.0, 0.0, False))
    assert out.clip_flags & P.CLIP_BATTERY_DISCHARGE
    assert out.battery_power <= p_max + 1e-6
    assert out.battery_power == pytest.approx(p_max, abs=1.0)
    t_expected = (p_max - AUX_W) * 0.9 / (rpm(10.0, 4) * math.pi / 30.0)
    assert out.t_motor == pytest.approx(t_expected, rel=1e-6)


def test_battery_charge_limit_moves_braking_to_friction():
    veh = make_vehicle(i_max_charge=50.0)
    p_chg = OCV * 50.0 + R_INT * 50.0 ** 2              # 32.75 kW into the terminals
    p = Plant(veh)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, -600.0, 0.0, False))
    assert out.clip_flags & P.CLIP_BATTERY_CHARGE and out.clip_flags & P.REGEN_TO_FRICTION
    assert out.battery_power == pytest.approx(-p_chg, abs=1.0)
    assert out.battery_power >= -p_chg - 1e-6
    lost = out.t_motor - (-600.0)
    assert lost > 0.0
    assert out.t_friction_brake_wheel == pytest.approx(lost * RATIOS[3] * FINAL / ETA, rel=1e-9)
    # the total braking is what was commanded
    f_total = (out.t_motor * RATIOS[3] * FINAL / ETA - out.t_friction_brake_wheel) / R_WHEEL
    assert f_total == pytest.approx(-600.0 * RATIOS[3] * FINAL / ETA / R_WHEEL, rel=1e-9)


def test_driving_charging_clip_does_not_add_friction():
    veh = make_vehicle(i_max_charge=50.0)
    p = Plant(veh)
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(500.0, -400.0, 0.0, True))      # net traction: not a braking command
    assert out.clip_flags & P.CLIP_BATTERY_CHARGE
    assert not out.clip_flags & P.REGEN_TO_FRICTION and out.t_friction_brake_wheel == 0.0
    assert out.mode == OM.DRIVING_CHARGING


def test_soc_window_raises_unless_allowed():
    veh = make_vehicle(soc_window=(0.3, 0.8))
    p = Plant(veh, soc0=0.300001)
    p.reset(speed=10.0, gear=4)
    with pytest.raises(BatteryLimitError, match='operating window'):
        for _ in range(100):
            p.step(PlantCommand(0.0, 650.0, 0.0, False))
    p = Plant(veh, soc0=0.300001, allow_soc_outside_window=True)
    p.reset(speed=10.0, gear=4)
    flags = 0
    for _ in range(100):
        flags |= p.step(PlantCommand(0.0, 650.0, 0.0, False)).clip_flags
    assert flags & P.SOC_OUTSIDE_WINDOW and p.soc < 0.3
    with pytest.raises(BatteryLimitError, match='initial SoC'):
        Plant(veh, soc0=0.95)


def test_shift_schedule_gets_the_throttle(vehicle):
    # synthetic schedule: 2 -> 3 above 12 km/h at zero throttle, above 18 km/h at full throttle
    p = Plant(vehicle)
    p.reset(speed=15.0 / 3.6, gear=2)
    out = p.step(PlantCommand(0.0, 0.0, 0.0, False), throttle=1.0)
    assert out.gear == 2 and out.gear_next == 2 and p.state.gear == 2
    out = p.step(PlantCommand(0.0, 0.0, 0.0, False), throttle=0.0)
    assert out.gear_next == 3 and p.state.gear == 3
    out = p.step(PlantCommand(0.0, 0.0, 0.0, False), throttle=float('nan'))
    assert out.clip_flags & P.CLIP_THROTTLE


@pytest.mark.parametrize('te, tm, on, mode', [
    (300.0, 200.0, True, OM.HYBRID), (300.0, -200.0, True, OM.DRIVING_CHARGING),
    (300.0, 0.0, True, OM.ENGINE_ONLY), (0.0, 200.0, False, OM.PURE_ELECTRIC),
    (0.0, -200.0, False, OM.REGEN_BRAKING), (0.0, 0.0, False, OM.IDLE), (0.0, 0.0, True, OM.IDLE),
])
def test_modes(vehicle, te, tm, on, mode):
    p = Plant(vehicle)
    p.reset(speed=10.0, gear=4)
    assert p.step(PlantCommand(te, tm, 0.0, on)).mode == mode
    assert MODE_NAMES[mode] == OM(mode).name.lower()


def test_state_before_step(vehicle):
    p = Plant(vehicle, soc0=0.55)
    st = p.state
    assert (st.t, st.speed, st.distance, st.gear, st.soc, st.engine_on) == (0.0, 0.0, 0.0, 2, 0.55, False)
    assert st.battery_voltage == OCV and st.ocv == OCV
    p.reset(speed=10.0, gear=4)
    assert p.state.n_in == pytest.approx(rpm(10.0, 4))
    with pytest.raises(ValueError):
        p.reset(speed=-1.0)
    with pytest.raises(ValueError):
        Plant(vehicle, dt=0.0)
