"""Hostile inputs (NaN, inf, huge, negative, wrong types): commands always finite and within limits."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hev_msgs_py.data import MODE_NAMES
from hev_ecms_controller.config import EcmsParams
from hev_ecms_controller.ecms import EcmsController
from hev_ecms_controller.strategies import STRATEGIES

hostile = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2.0, max_value=2.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, 1.0, 5e-324]),
    st.integers(min_value=-10 ** 12, max_value=10 ** 12),
    st.none(),
    st.text(max_size=3),
)
unit = st.one_of(st.floats(min_value=0.0, max_value=1.0), hostile)
speed = st.one_of(st.floats(min_value=0.0, max_value=30.0), hostile)
gear = st.one_of(st.integers(min_value=1, max_value=6), st.integers(min_value=-3, max_value=9),
                 st.floats(min_value=0.0, max_value=7.0), hostile)
level = st.one_of(st.none(), st.integers(min_value=-3, max_value=3), hostile)
step_inputs = st.tuples(unit, unit, speed, gear, unit, level)


def _check(c, vehicle, r):
    for name in ('t_engine', 't_motor', 't_friction_brake_wheel', 'ef', 'fuel_rate_gps', 'battery_power_w',
                 't_demand_in', 't_brake_demand_wheel', 'cost_gps', 'regen_delta'):
        assert math.isfinite(getattr(r, name)), name
    assert r.mode in MODE_NAMES
    assert isinstance(r.engine_on, bool) and isinstance(r.infeasible, bool)
    last = c.guard.last                      # the inputs actually used (held if rejected)
    v, g, soc = last['speed'], last['gear'], last['soc']
    assert 0.0 <= v <= c.params.v_max_mps and 1 <= g <= 6 and 0.0 <= soc <= 1.0
    n = vehicle.driveline.n_in_rpm(v, g)
    eng, mot, bat = vehicle.engine, vehicle.motor, vehicle.battery
    tol = 1e-6
    if r.engine_on:
        assert eng.n_idle_rpm <= n <= eng.n_max_rpm
        assert -tol <= r.t_engine <= eng.t_max_s(n) + tol
    else:
        assert r.t_engine == 0.0 and r.fuel_rate_gps == 0.0
    ov = mot.overload_factor_max
    assert -ov * mot.t_max_generating_s(n) - tol <= r.t_motor <= mot.t_max_motoring_s(n) + tol
    if r.t_motor < -mot.t_max_generating_s(n) - tol:
        assert r.t_brake_demand_wheel > 0          # overload only while braking
    assert 0.0 <= r.t_friction_brake_wheel <= r.t_brake_demand_wheel + tol
    assert c.params.ef_min <= r.ef <= c.params.ef_max
    # battery terminal power within the pack limits (the aux load is the only thing beyond the split)
    p_el = r.battery_power_w - vehicle.aux_power_w
    assert p_el <= max(bat.p_max_discharge_s(soc) - vehicle.aux_power_w, 0.0) + 1.0
    assert p_el >= -bat.p_max_charge_s(soc) - vehicle.aux_power_w - 1.0
    if r.t_brake_demand_wheel == 0.0 and r.t_demand_in > 0:
        assert r.t_engine + r.t_motor >= -tol      # never opposes a traction demand


@pytest.mark.parametrize('strategy', STRATEGIES)
@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(seq=st.lists(step_inputs, min_size=1, max_size=12))
def test_hostile_sequences(vehicle, strategy, seq):
    c = EcmsController(vehicle, EcmsParams(strategy=strategy, s0=2.6, k_soc=30.0, lambda_style=0.5))
    for thr, brk, v, g, soc, lvl in seq:
        r = c.step(thr, brk, v, g, soc, style_level=lvl)
        _check(c, vehicle, r)


def test_rejection_holds_last_valid_and_counts(vehicle):
    c = EcmsController(vehicle, EcmsParams(s0=2.6))
    r0 = c.step(0.3, 0.0, 8.0, 3, 0.6)
    assert not r0.input_rejected and r0.warnings == 0
    r1 = c.step(math.nan, -1.0, math.inf, 9, 1.5, style_level=math.nan)
    assert r1.input_rejected and r1.warnings == 6
    assert c.guard.last == {'throttle': 0.3, 'brake': 0.0, 'speed': 8.0, 'gear': 3, 'soc': 0.6, 'level': 0.0}
    assert r1.t_demand_in == r0.t_demand_in           # held input -> same demand
    r2 = c.step(0.3, 0.0, 8.0, 2.5, 0.6)              # non-integer gear
    assert r2.input_rejected and r2.warnings == 7 and c.guard.counts['gear'] == 2


def test_random_many_points_deterministic(vehicle):
    """Thousands of random (partly hostile) points: finite, within limits, and bit-identical on repeat."""
    rng = np.random.Generator(np.random.PCG64(11))
    raw = rng.uniform(-0.5, 1.5, (3000, 6))
    raw[rng.uniform(size=raw.shape) < 0.03] = np.nan
    raw[:, 2] *= 25.0
    raw[:, 3] = np.round(raw[:, 3] * 6.0)
    raw[:, 5] = np.round(raw[:, 5] * 6.0 - 3.0)
    outs = []
    for rep in range(2):
        c = EcmsController(vehicle, EcmsParams(strategy='aecms_style_soc', s0=2.6))
        res = []
        for row in raw.tolist():
            r = c.step(*row[:5], style_level=row[5])
            _check(c, vehicle, r)
            res.append(r)
        outs.append(res)
    assert outs[0] == outs[1]
