import math

import numpy as np
import pytest

from hev_powertrain import dynamics


def test_road_load_at_30_kmh(vehicle):
    # v = 30 km/h = 8.3333 m/s, flat, a = 0 (Eq. 3):
    #   rolling  m g f       = 18000 * 9.81 * 0.01                    = 1765.80 N
    #   aero     1/2 Cd rho A v^2 = 0.5 * 0.65 * 1.2 * 6.73 * 69.4444 =  182.27 N
    #   total                                                          = 1948.07 N
    assert dynamics.road_load_force(30 / 3.6, 0.0, vehicle) == pytest.approx(1948.07, abs=0.01)
    # with a = 0.5 m/s^2: + delta m a = 1.04 * 18000 * 0.5 = 9360 N
    assert dynamics.road_load_force(30 / 3.6, 0.5, vehicle) == pytest.approx(1948.07 + 9360.0, abs=0.01)
    # torque at the wheel = F r = 1948.07 * 0.5715 = 1113.32 N*m
    assert dynamics.road_load_torque(30 / 3.6, 0.0, vehicle) == pytest.approx(1113.32, abs=0.01)


def test_grade_and_inverse(vehicle):
    th = math.atan(0.05)    # 5 % grade: + m g sin(th) = 18000*9.81*0.049938 = 8818.1 N, rolling * cos(th)
    f = dynamics.road_load_force(0.0, 0.0, vehicle, grade=th)
    assert f == pytest.approx(1765.8 * math.cos(th) + 8818.07, abs=0.1)
    a = dynamics.acceleration(dynamics.road_load_force(10.0, 0.7, vehicle), 10.0, vehicle)
    assert a == pytest.approx(0.7)
    v = np.array([0.0, 30 / 3.6])
    assert np.allclose(dynamics.road_load_force_np(v, 0.0, vehicle), [1765.8, 1948.0708])


def test_input_speed_and_wheel_torque(vehicle, vehicle_v1):
    assert 0.88 <= vehicle.driveline.eta_i <= 0.95                  # the default's calibrated eta_i, in its bounds
    d = vehicle_v1.driveline                                        # eta_i = 0.92 for the hand numbers
    assert d.gear_ratios == (6.25, 3.583, 2.22, 1.36, 1.0, 0.74) and d.final_drive == 6.17
    # Eq. 14, gear 3 at 30 km/h: 8.3333/0.5715 * 2.22 * 6.17 = 199.73 rad/s -> * 60/(2 pi) = 1907.27 rpm
    assert d.n_in_rpm(30 / 3.6, 3) == pytest.approx(1907.27, abs=0.01)
    # Eq. 13: 100 N*m * 0.92 * 2.22 * 6.17 = 1260.16 N*m; reverse flow: -100 * 13.6974 / 0.92 = -1488.85
    assert d.wheel_torque(100.0, 3) == pytest.approx(1260.16, abs=0.01)
    assert d.wheel_torque(-100.0, 3) == pytest.approx(-1488.85, abs=0.01)
    assert d.input_torque(d.wheel_torque(-100.0, 3), 3) == pytest.approx(-100.0)
    # Eq. 11-12 clutch
    assert d.clutch_torque(300.0, True) == 300.0 and d.clutch_torque(300.0, False) == 0.0
    assert d.clutch_speed(900.0, 1200.0, False) == 1200.0 and d.clutch_speed(900.0, 900.0, True) == 900.0


def test_shift_up_down_with_hysteresis(vehicle):
    s = vehicle.shift
    assert (s.initial_gear, s.min_gear, s.max_gear) == (2, 2, 6)
    # throttle 0.4: 2->3 upshift line 16 km/h, 3->2 downshift line 12 km/h
    assert s.next_gear(2, 15.9, 0.4) == 2
    assert s.next_gear(2, 16.1, 0.4) == 3
    assert s.next_gear(3, 13.0, 0.4) == 3      # inside the hysteresis band: stays
    assert s.next_gear(3, 11.9, 0.4) == 2
    # throttle 0.5 interpolates between the 0.4 and 0.6 points: up line (16+18)/2 = 17 km/h
    assert s.next_gear(2, 16.9, 0.5) == 2 and s.next_gear(2, 17.1, 0.5) == 3
    # kick-down: at 20 km/h in gear 3 full throttle (down line 17) stays, at 16 km/h shifts down
    assert s.next_gear(3, 20.0, 1.0) == 3 and s.next_gear(3, 16.0, 1.0) == 2
    # one step per call, never below 2 or above 6; settled_gear iterates
    assert s.next_gear(2, 100.0, 0.0) == 3
    assert s.settled_gear(2, 50.0, 0.0) == 6
    assert s.next_gear(2, 0.0, 0.0) == 2 and s.next_gear(1, 0.0, 0.0) == 2
    assert s.next_gear(6, 100.0, 1.0) == 6
