import math

import numpy as np
import pytest

from hev_powertrain.battery import BatteryLimitError


# ------------------------------------------------------------------------------------------------ engine
def test_engine_point(vehicle, vehicle_v1):
    e = vehicle_v1.engine
    # Willans model at n = 1500 rpm, T = 450 N*m (a node of the generated table):
    #   T_fric = 73 + 4.6*1.5 = 79.9 N*m;  eta_ind = 0.539 - 0.0576*(-0.03)^2 = 0.538948
    #   enrichment 1 + 0.1445*(450/600)^2 = 1.081281;  w = 157.0796 rad/s
    #   P_fuel = 157.0796 * (450 + 79.9) / 0.538948 * 1.081281 = 166995 W -> 166995/42700 = 3.9109 g/s
    #   P_e = 450 * 157.0796 = 70685.8 W (Eq. 6) -> BSFC = 3.9109*3.6e6/70685.8 = 199.18 g/kWh (Eq. 4)
    assert e.bsfc_s(1500.0, 450.0) == pytest.approx(199.18, abs=0.01)
    assert e.fuel_rate_s(1500.0, 450.0) == pytest.approx(3.9109, abs=2e-4)
    assert e.fuel_rate_s(1500.0, 450.0, on=False) == 0.0
    # idle (on, unloaded) at 800 rpm: T_fric = 76.68, eta = 0.539 - 0.0576*0.73^2 = 0.508305,
    #   w = 83.776 -> P_fuel = 83.776*76.68/0.508305 = 12638 W -> 0.2960 g/s; also for T < 0 (dragged)
    assert e.fuel_rate_s(800.0, 0.0) == pytest.approx(0.2960, abs=1e-4)
    assert e.fuel_rate_s(800.0, -50.0) == e.fuel_rate_s(800.0, 0.0)
    assert e.t_drag_s(800.0) == pytest.approx(76.68, abs=1e-3)
    assert math.isinf(e.bsfc_s(800.0, 0.0))
    assert e.fuel_rate(np.array([800.0, 1500.0]), np.array([0.0, 450.0]), on=np.array([False, True])).tolist() \
        == pytest.approx([0.0, 3.9109], abs=2e-4)
    # the shipped default applies its calibrated efficiency level (engine.fuel_scale) to the whole map, idle included
    import yaml
    from hev_powertrain.paths import config_path
    scale = yaml.safe_load(config_path('vehicles/city_bus_18t.yaml').read_text())['engine']['fuel_scale']['value']
    assert 0.95 <= scale <= 1.05                                 # the bounds of config/calibration.yaml
    for n, t in ((1500.0, 450.0), (800.0, 0.0), (2200.0, 300.0)):
        assert vehicle.engine.fuel_rate_s(n, t) == pytest.approx(scale * e.fuel_rate_s(n, t), rel=1e-12)


def test_engine_calibration_targets(vehicle_v1):
    e = vehicle_v1.engine                                          # the map as generated (the default scales it)
    p, n_p = e.peak_power()
    assert p == pytest.approx(125e3, abs=2e3)                  # Table I 125 kW
    assert 2200 <= n_p <= 2600
    n = np.arange(800.0, 2600.1, 10.0)
    assert np.max(e.t_max(n)) == pytest.approx(600.0)          # Table I 600 N*m
    assert e.t_max_s(800.0) > 0 and e.n_idle_rpm == 800 and e.n_max_rpm == 2600
    T = np.arange(5.0, 700.1, 5.0)
    N, TT = np.meshgrid(n, T, indexing='ij')
    tmax = e.t_max(N)
    b = np.where(TT <= tmax, e.bsfc(N, TT), np.inf)
    i = np.unravel_index(np.argmin(b), b.shape)
    assert 195.0 <= b[i] <= 205.0                               # Fig. 3 best ~198-200 g/kWh
    assert 1200.0 <= N[i] <= 1800.0                             # at mid speed
    assert 0.6 <= TT[i] / tmax[i] <= 0.9                        # at 60-90 % load
    assert np.all(e.bsfc(n, 50.0) > 400.0)                      # > 400 g/kWh at light load (<= 50 N*m)
    # shape (as in published heavy-duty diesel maps): at every speed BSFC falls steeply from light load
    # towards the best region; the per-speed minimum is U-shaped over speed (best in the middle)
    for k in range(0, n.size, 20):
        row = b[k][T <= 0.5 * tmax[k, 0]]
        assert np.all(np.diff(row) < 0)
    best_per_speed = np.min(b, axis=1)
    k_best = int(np.argmin(best_per_speed))
    assert best_per_speed[0] > best_per_speed[k_best] + 5 and best_per_speed[-1] > best_per_speed[k_best] + 10


def test_fuel_row_matches_map(vehicle):
    e = vehicle.engine
    tq, row = e.fuel_row(1234.5)
    cand = np.linspace(-20.0, 650.0, 41)
    assert np.allclose(np.interp(cand, tq, row), e.fuel_rate(1234.5, cand), rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------ motor
def test_motor_point_eq8(vehicle):
    m = vehicle.motor
    # loss model at n = 1500 rpm (w = 157.0796 rad/s), |T| = 300 N*m: P = 47123.9 W,
    #   loss = 0.014*300^2 + 5*157.0796 + 0.02*157.0796^2 + 400 = 1260 + 785.4 + 493.5 + 400 = 2938.9 W
    #   motoring eta = 47123.9/(47123.9+2938.9) = 0.9413 -> Eq. 8 P_m = T n/(9550 eta) = 47123.9/0.9413 = 50062.6 W
    #   generating eta = (47123.9-2938.9)/47123.9 = 0.9376 -> Eq. 8 P_m = T n eta/9550 = -47123.9*0.9376 = -44183 W
    assert m.eff_s(1500.0, 300.0) == pytest.approx(0.9413, abs=1e-4)
    assert m.elec_power_s(1500.0, 300.0) == pytest.approx(300 * 1500 / 9549.297 / 0.9413 * 1e3, rel=1e-6)
    assert m.elec_power_s(1500.0, 300.0) == pytest.approx(50062.6, abs=1.0)
    assert m.eff_s(1500.0, -300.0) == pytest.approx(0.9376, abs=1e-4)
    assert m.elec_power_s(1500.0, -300.0) == pytest.approx(-44183.0, abs=5.0)
    assert m.elec_power_s(0.0, 500.0) == 0.0


def test_motor_limits_and_eff_range(vehicle):
    m = vehicle.motor
    assert m.t_max_motoring_s(1000.0) == 650.0 and m.t_max_generating_s(1000.0) == 650.0
    assert m.n_base_rpm == pytest.approx(2203.6, abs=0.1)      # 150e3 / 650 / (pi/30)
    assert m.t_max_motoring_s(2600.0) == pytest.approx(150e3 / (2600 * math.pi / 30))   # 550.9 N*m
    assert m.t_max_motoring_s(3100.0) == 0.0
    assert m.t_max_motoring_s(1000.0, overload=1.2) == pytest.approx(780.0)
    assert m.overload_factor_max == 1.3
    assert m.clip_torque_s(1000.0, -900.0) == -650.0
    z = m.eff_map.z
    assert 0.75 <= z.min() and z.max() <= 0.95 and z.max() == pytest.approx(0.95)   # Fig. 4 range
    assert m.eff_map.y[0] <= -845 and m.eff_map.y[-1] >= 845 and m.eff_map.x[-1] >= 3000


# ------------------------------------------------------------------------------------------------ battery
def test_rint_step(vehicle):
    b = vehicle.battery
    # SoC 0.6: U_oc = 658.2 V, R_dis = 0.12 ohm; discharge P = 50 kW for dt = 1 s
    #   disc = 658.2^2 - 4*0.12*50000 = 409227.24, sqrt = 639.7087
    #   Eq. 9/10: I = (658.2 - 639.7087)/(2*0.12) = 77.047 A;  dSoC = -77.047/(70*3600) = -3.0574e-4
    #   V = 658.2 - 0.12*77.047 = 648.954 V  (check: V I = 50000 W)
    soc, i, v = b.step(0.6, 50e3, 1.0)
    assert i == pytest.approx(77.047, abs=1e-3)
    assert soc == pytest.approx(0.6 - 3.0574e-4, abs=1e-8)
    assert v == pytest.approx(648.954, abs=1e-3)
    assert b.soc_rate_s(50e3, 0.6) == pytest.approx(-3.0574e-4, rel=1e-4)
    # charge P = -40 kW, R_chg = 0.115: I = (658.2 - sqrt(658.2^2 + 4*0.115*40000))/0.23 = -60.140 A
    soc, i, v = b.step(0.6, -40e3, 1.0)
    assert i == pytest.approx(-60.140, abs=1e-3) and v == pytest.approx(665.116, abs=1e-3)
    assert b.q_max_c == 70 * 3600 and b.capacity_ah == 70
    assert b.ocv_s(0.5) == pytest.approx(651.2)


def test_battery_limits(vehicle):
    b = vehicle.battery
    # power limits at SoC 0.6: discharge current limit 300 A -> 658.2*300 - 0.12*300^2 = 186660 W
    assert b.p_max_discharge_s(0.6) == pytest.approx(186660.0)
    # charge 250 A -> 658.2*250 + 0.115*250^2 = 171737.5 W
    assert b.p_max_charge_s(0.6) == pytest.approx(171737.5)
    assert np.allclose(b.p_max_discharge(np.array([0.6])), 186660.0)
    with pytest.raises(BatteryLimitError, match=r'physical range \[0, 1\]'):
        b.step(0.0001, 200e3, 10.0)
    with pytest.raises(BatteryLimitError, match='operating window'):
        b.step(0.3001, 100e3, 10.0, strict=True)
    b.step(0.3001, 100e3, 10.0)            # not strict: only physical limits
    with pytest.raises(BatteryLimitError, match='Rint maximum'):
        b.current_s(2e6, 0.6)
    with pytest.raises(BatteryLimitError, match=r'operating window \[0.3, 0.9\]'):
        b.check_window(0.95)
    assert b.in_window(0.6) and not b.in_window(0.29)


# ------------------------------------------------------------------------------------------------ pedal
def test_pedal_map(vehicle):
    p = vehicle.pedal
    # standstill, full throttle: launch speed 800 rpm -> T_e,max(800) + T_m,max(800) = 420 + 650 = 1070 N*m
    assert p.demand(1.0, 0.0, 0.0, 2) == (1070.0, 0.0)
    # 10 m/s in gear 4: n = 10/0.5715*1.36*6.17*60/(2 pi) = 1402.10 rpm; T_e,max = 600, T_m,max = 650,
    #   drag = 73 + 4.6*1.40210 = 79.450 -> Eq. 5: -79.450 + 0.5*(1250 + 79.450) = 585.275 N*m
    t, tb = p.demand(0.5, 0.0, 10.0, 4)
    assert t == pytest.approx(585.275, abs=1e-3) and tb == 0.0
    # small throttle only covers the engine drag -> no traction demand (Eq. 5 clipped at 0)
    assert p.demand(0.05, 0.0, 10.0, 4)[0] == 0.0 and p.demand_eq5(0.05, 1402.1) < 0
    # brake 0.5: 0.5 * 18000 kg * 5.0 m/s^2 * 0.5715 m = 25717.5 N*m at the wheels
    assert p.demand(0.0, 0.5, 10.0, 4) == (0.0, pytest.approx(25717.5))
    assert p.demand(1.7, 2.0, 0.0, 2) == (1070.0, pytest.approx(51435.0))   # clamped to 1
    with pytest.raises(ValueError, match='NaN'):
        p.demand(float('nan'), 0.0, 1.0, 2)
