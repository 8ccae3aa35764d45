"""Regenerative braking (Eq. 31): δ_a = 1.2 only while aggressive, capped by the overload factor."""
import pytest

from hev_msgs_py.data import OperatingMode
from hev_ecms_controller.config import EcmsParams
from hev_ecms_controller.ecms import EcmsController
from hev_ecms_controller.regen import regen_delta, regen_split


def test_regen_delta_rule():
    assert regen_delta(1, 1.2, 1.0, 1.5) == 1.2
    assert regen_delta(3, 1.2, 1.0, 1.5) == 1.2
    assert regen_delta(0, 1.2, 1.0, 1.5) == 1.0      # standstill / no level: not aggressive
    assert regen_delta(-2, 1.2, 1.0, 1.5) == 1.0
    assert regen_delta(2, 2.0, 1.0, 1.5) == 1.5      # capped by the plant's short-time overload factor
    assert regen_delta(2, 1.2, 1.0, 1.1) == 1.1


def test_regen_split_hand_values():
    # demand 10 000 N·m at the wheel, k = 20 -> 500 N·m wanted at the motor
    assert regen_split(10000.0, 20.0, 600.0, 1.0, 1e9) == (-500.0, 0.0)
    # limit 400 N·m × δ 1.2 = 480 N·m; friction takes 10 000 - 20·480 = 400 N·m at the wheel
    t, fr = regen_split(10000.0, 20.0, 400.0, 1.2, 1e9)
    assert t == pytest.approx(-480.0) and fr == pytest.approx(400.0)
    # battery cap below the torque cap
    t, fr = regen_split(10000.0, 20.0, 400.0, 1.2, 300.0)
    assert t == pytest.approx(-300.0) and fr == pytest.approx(4000.0)
    assert regen_split(10000.0, 20.0, 0.0, 1.2, 1e9) == (0.0, 10000.0)


def _hard_brake(vehicle):
    """(v, gear) where the braking demand at the motor exceeds 1.5 × the generating limit."""
    g = 3
    n = 1600.0
    v = vehicle.driveline.v_from_n_in(n, g)
    return v, g, n


@pytest.mark.parametrize('level,expect_delta', [(2, 1.2), (1, 1.2), (0, 1.0), (-1, 1.0), (-3, 1.0)])
def test_delta_only_while_aggressive(vehicle, level, expect_delta):
    v, g, n = _hard_brake(vehicle)
    c = EcmsController(vehicle, EcmsParams(strategy='aecms_style', s0=2.6))
    r = c.step(0.0, 1.0, v, g, 0.6, style_level=level)
    lim = vehicle.motor.t_max_generating_s(n)
    k = abs(vehicle.driveline.wheel_torque(-1.0, g))
    assert r.t_brake_demand_wheel / k > 1.5 * lim          # the demand really exceeds every cap
    assert r.regen_delta == expect_delta
    assert r.t_motor == pytest.approx(-expect_delta * lim, rel=1e-9)
    assert r.t_friction_brake_wheel == pytest.approx(r.t_brake_demand_wheel - k * expect_delta * lim)
    assert r.mode == OperatingMode.REGEN_BRAKING
    assert r.battery_power_w < 0


def test_delta_capped_by_overload_factor(vehicle):
    v, g, n = _hard_brake(vehicle)
    ov = vehicle.motor.overload_factor_max
    c = EcmsController(vehicle, EcmsParams(strategy='aecms_style', s0=2.6, delta_aggressive=ov + 1.0))
    r = c.step(0.0, 1.0, v, g, 0.6, style_level=3)
    assert r.regen_delta == ov
    assert r.t_motor == pytest.approx(-ov * vehicle.motor.t_max_generating_s(n), rel=1e-9)


def test_small_brake_all_regenerative(vehicle):
    v, g, n = _hard_brake(vehicle)
    c = EcmsController(vehicle, EcmsParams(strategy='aecms_style', s0=2.6))
    r = c.step(0.0, 0.02, v, g, 0.6, style_level=2)
    k = abs(vehicle.driveline.wheel_torque(-1.0, g))
    # all of it the motor's axle may take (brake blending: the vehicle's regen_share_max of the demand), the rest
    # to the friction brakes (none with ideal blending, share 1)
    share = vehicle.regen_share_max
    assert r.t_motor == pytest.approx(-share * r.t_brake_demand_wheel / k)
    assert r.t_friction_brake_wheel == pytest.approx((1.0 - share) * r.t_brake_demand_wheel, abs=1e-9)


def test_style_regen_off_for_plain_ecms(vehicle):
    v, g, n = _hard_brake(vehicle)
    c = EcmsController(vehicle, EcmsParams(strategy='ecms', s0=2.6))        # style_regen auto -> off
    r = c.step(0.0, 1.0, v, g, 0.6, style_level=3)
    assert r.regen_delta == 1.0
    c = EcmsController(vehicle, EcmsParams(strategy='ecms', s0=2.6, style_regen='on'))
    assert c.step(0.0, 1.0, v, g, 0.6, style_level=3).regen_delta == 1.2


def test_regen_bounded_by_soc_window_and_charge_limit(vehicle):
    v, g, n = _hard_brake(vehicle)
    bat = vehicle.battery
    c = EcmsController(vehicle, EcmsParams(strategy='aecms_style', s0=2.6))
    r = c.step(0.0, 1.0, v, g, bat.soc_max, style_level=2)
    # at soc_max no net charging: the motor may only cover the auxiliary load
    assert r.battery_power_w == pytest.approx(0.0, abs=1.0)
    assert r.t_motor <= 0.0
    k = abs(vehicle.driveline.wheel_torque(-1.0, g))
    assert -r.t_motor * k + r.t_friction_brake_wheel == pytest.approx(r.t_brake_demand_wheel)
    # charge-power limit respected at every SoC inside the window
    for soc in (bat.soc_min, 0.5, 0.7):
        r = c.step(0.0, 1.0, v, g, soc, style_level=2)
        assert r.battery_power_w >= -bat.p_max_charge_s(soc) - 1.0


def test_no_regen_at_standstill(vehicle):
    c = EcmsController(vehicle, EcmsParams(s0=2.6))
    r = c.step(0.0, 0.5, 0.0, 2, 0.6)
    assert r.t_motor == 0.0 and r.t_friction_brake_wheel == r.t_brake_demand_wheel > 0
