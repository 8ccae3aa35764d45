"""Metrics (Eq. 32-33 and the Table III-V quantities) on hand-made traces with hand-computed values."""
import math

import numpy as np
import pytest

from hev_experiments import metrics as M
from hev_msgs_py.data import OperatingMode as OM

C = M.EvaluationConstants(soc_ref=0.6, diesel_lhv_j_per_kg=42.6e6, diesel_density_kg_per_l=0.835,
                          eta_engine=0.4, eta_motor=0.9)


def test_eq32_soc_energy():
    # (0.61 - 0.6) * 70 Ah * 3600 s/h * 650 V = 0.01 * 163.8e6 J = 1.638e6 J
    assert M.soc_energy_j(0.61, 0.6, 70.0, 650.0) == pytest.approx(1.638e6)
    assert M.soc_energy_j(0.6, 0.6, 70.0, 650.0) == 0.0


def test_eq33_equivalent_fuel():
    # 2 kg fuel over 5 km, battery ends 1.638 MJ above the reference:
    # fuel worth = 1.638e6 / (42.6e6 * 0.4 * 0.9) = 0.106808 kg -> net 1.893192 kg -> 2.267296 L -> 45.346 L/100 km
    xi = M.equivalent_fuel_l_per_100km(2000.0, 1.638e6, 5000.0, C)
    assert xi == pytest.approx((2.0 - 1.638e6 / (42.6e6 * 0.36)) / 0.835 / 0.05, rel=1e-12)
    assert xi == pytest.approx(45.3460, abs=1e-3)
    # charge taken from the battery costs fuel: xi rises above the raw consumption
    assert M.equivalent_fuel_l_per_100km(2000.0, -1.638e6, 5000.0, C) > 2.0 / 0.835 / 0.05
    assert math.isnan(M.equivalent_fuel_l_per_100km(1.0, 0.0, 0.0, C))


def _trace():
    # 6 steps of 1 s. Engine on in steps 1-3 and 5 -> starts at 1 and 5, stop at 4: 3 switches.
    return {
        't': np.arange(6.0), 'dt': 1.0,
        'speed': np.array([0, 5, 10, 10, 5, 0.0]),
        'distance': np.array([0, 5, 15, 25, 30, 30.0]),
        'soc': np.array([0.6, 0.6, 0.59, 0.59, 0.6, 0.62]),
        'fuel_g': np.array([0, 1, 3, 5, 5, 6.0]),
        'fuel_rate_gps': np.array([0, 2, 2, 0, 0, 1.0]),
        'engine_on': np.array([0, 1, 1, 1, 0, 1], bool),
        'engine_speed': np.array([0, 100, 100, 100, 0, 100.0]),         # rad/s
        'engine_torque': np.array([0, 180, 180, -10, 0, 0.0]),           # N m -> 18 kW in steps 1, 2
        'mode': np.array([OM.IDLE, OM.ENGINE_ONLY, OM.HYBRID, OM.REGEN_BRAKING, OM.REGEN_BRAKING, OM.IDLE]),
        'mech_brake_force_n': np.array([0, 0, 0, 2000, 4000, 0.0]),
        'mech_brake_energy_j': np.array([0, 0, 0, 0, 20000, 40000.0]),
        'battery_power_w': np.array([0, 1000, 2000, -3000, -3000, 0.0]),
        'style_truth': np.array([-1, 1, 1, 0, 0, -1]),
    }


def test_trace_metrics_by_hand():
    m = M.compute_metrics(_trace(), capacity_ah=70.0, u_oc_nominal_v=650.0, constants=C)
    assert m['distance_km'] == pytest.approx(0.03)
    assert m['fuel_g'] == 6.0 and m['soc_final'] == 0.62
    assert m['soc_deviation'] == pytest.approx(0.02)
    assert m['e_dsoc_j'] == pytest.approx(0.02 * 70 * 3600 * 650)
    assert m['share_regen_braking'] == pytest.approx(2 / 6) and m['share_idle'] == pytest.approx(2 / 6)
    assert m['share_hybrid_of_active'] == pytest.approx(1 / 4)
    assert m['engine_starts'] == 2 and m['engine_on_off_count'] == 3
    # positive engine work: 2 steps x 18 kW x 1 s = 36 kJ = 0.01 kWh; fuel while on = 2+2+0+1 = 5 g -> 500 g/kWh
    assert m['engine_work_kwh'] == pytest.approx(0.01)
    assert m['mean_bsfc_g_per_kwh'] == pytest.approx(500.0)
    assert m['mean_mech_brake_force_kn'] == pytest.approx(3.0)         # mean of 2 kN and 4 kN while braking
    assert m['mech_brake_energy_j'] == 40000.0
    assert m['battery_net_energy_j'] == pytest.approx(-3000.0)
    assert m['total_energy_j'] == pytest.approx(6e-3 * 42.6e6 - 3000.0)


def test_style_accuracy_against_period_truth():
    tr = _trace()
    tr.update(period_s=2.0, period_end_s=np.array([2.0, 4.0, 6.0]), level=np.array([2, -1, 0]))
    # period 0 (t=0,1): moving sample at t=1 is aggressive -> truth 1, level 2 correct
    # period 1 (t=2,3): labels 1, 0 -> tie -> moderate; level -1 correct; period 2 idle level 0 excluded
    m = M.style_metrics(tr)
    assert m['accuracy_aggressive'] == 1.0 and m['accuracy_moderate'] == 1.0
    assert m['level_share_+2'] == pytest.approx(1 / 3) and m['recognised_aggressive_share'] == 0.5
    tr['level'] = np.array([-3, 1, 0])
    m = M.style_metrics(tr)
    assert m['accuracy_aggressive'] == 0.0 and m['accuracy_moderate'] == 0.0


def test_constants_file_validation(tmp_path):
    p = tmp_path / 'ev.yaml'
    p.write_text('evaluation:\n  soc_ref: 0.6\n  eta_engine: 4.0\n  eta_motor: 0.9\n')
    with pytest.raises(M.MetricsConfigError, match=r"ev.yaml: key 'evaluation.eta_engine': got 4.0, expected a number"):
        M.EvaluationConstants.load(p)
    p.write_text('evaluation:\n  soc_ref: 0.6\n')
    with pytest.raises(M.MetricsConfigError, match="key 'evaluation.eta_engine': got '<missing>'"):
        M.EvaluationConstants.load(p)
    p.write_text('evaluation:\n  soc_ref: 0.6\n  eta_engine: 0.4\n  eta_motor: 0.9\n')
    c = M.EvaluationConstants.load(p)
    from hev_powertrain.config import load_vehicle
    v = load_vehicle()                      # the fuel's heating value and density come from the vehicle config
    assert c.diesel_lhv_j_per_kg == v.engine.fuel_lhv_j_per_g * 1000 and c.diesel_density_kg_per_l == 0.835
