"""The DP's braking overload option and the vehicle file's optional keys (accessories, brake blending) in the DP."""
import math

import numpy as np
import pytest

from hev_experiments.dp import DemandTrace, DPOptions, build_controls


def _demand(vehicle, n=(1200.0, 1500.0, 400.0), t_tr=(300.0, 0.0, 0.0), t_b=(0.0, 4000.0, 3000.0), v=None):
    k = len(n)
    gear = np.full(k, 3)
    speed = np.asarray(v if v is not None else [x / vehicle.driveline.rpm_per_mps(3) for x in n], float)
    return DemandTrace(0.02, gear, np.asarray(n, float), np.asarray(t_tr, float), np.asarray(t_b, float), speed, 10.0)


@pytest.fixture(scope='module')
def vehicle():
    from hev_powertrain.config import load_vehicle
    return load_vehicle()


def test_defaults_are_the_sweeps_fair_bound():
    o = DPOptions()
    assert o.delta == 1.2 and o.boundary_line


def test_braking_candidates_include_the_overload_and_the_rated_rule(vehicle):
    d = _demand(vehicle, t_b=(0.0, 40000.0, 3000.0))              # step 1: far more than the motor can take
    c = build_controls(vehicle, d, DPOptions())
    lim = float(vehicle.motor.t_max_generating(1500.0))
    tm = -c.t_motor[1][c.feasible[1]]
    assert max(tm) == pytest.approx(1.2 * lim)                     # delta 1.2 (within the 1.3 overload factor)
    assert np.any(np.isclose(tm, lim))                             # the rated rule (ECMS, delta_m = 1)
    assert np.any(tm == 0.0)                                       # and no regeneration at all
    c1 = build_controls(vehicle, d, DPOptions(delta=1.0))
    assert max(-c1.t_motor[1][c1.feasible[1]]) == pytest.approx(lim)


def test_blending_rules_bound_the_braking_candidates(vehicle):
    import dataclasses
    veh = dataclasses.replace(vehicle, regen_share_max=0.6, regen_min_speed_mps=2.0)
    d = _demand(veh, t_b=(0.0, 4000.0, 3000.0))
    c = build_controls(veh, d, DPOptions())
    k = abs(veh.driveline.wheel_torque(-1.0, 3))
    assert max(-c.t_motor[1][c.feasible[1]]) * k == pytest.approx(0.6 * 4000.0)
    assert d.speed[2] < 2.0 and np.all(c.t_motor[2][c.feasible[2]] == 0.0)   # below the regen minimum speed


def test_engine_driven_accessories_in_the_fuel_and_the_torque_limit(vehicle):
    import dataclasses
    veh = dataclasses.replace(vehicle, aux_engine_power_w=5000.0)
    d = _demand(veh, n=(1200.0,), t_tr=(300.0,), t_b=(0.0,))
    c = build_controls(veh, d, DPOptions())
    t_acc = 5000.0 / (1200.0 * math.pi / 30.0)
    on = c.engine_on[0] & c.feasible[0]
    te = c.t_engine[0][on]
    np.testing.assert_allclose(c.fuel_g[0][on], np.asarray(veh.engine.fuel_rate(1200.0, te + t_acc)) * 0.02,
                               rtol=1e-12)
    assert te.max() <= float(veh.engine.t_max(1200.0)) - t_acc + 1e-9
    off = ~c.engine_on[0] & c.feasible[0]
    assert np.all(c.fuel_g[0][off] == 0.0)                          # the accessories stop with the engine
