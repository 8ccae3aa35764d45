"""The example plug-in: registered by its entry point, its thermostat rules, and a run on the offline path."""
import dataclasses

import numpy as np
import pytest

from hev_ecms_controller.config import EcmsParams
from hev_ecms_controller.ecms import EcmsController
from hev_ecms_controller.registry import available_strategies, make_strategy, strategy_info, StrategyContext
from hev_powertrain.config import load_vehicle
from hev_thermostat import Thermostat


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


def controller(vehicle, **kw):
    return EcmsController(vehicle, EcmsParams(strategy='thermostat', s0=2.6, **kw))


def test_registered_by_its_entry_point():
    assert 'thermostat' in available_strategies()
    info = strategy_info('thermostat')
    assert info['target'] == 'hev_thermostat.thermostat:Thermostat'
    assert info['origin'] == 'distribution hev_thermostat'
    assert info['split'] and not info['uses_style'] and not info['style_regen']
    EcmsParams(strategy='thermostat').validate('test')       # the node's parameter accepts the name


def test_best_bsfc_line_is_the_map_minimum(vehicle):
    th = Thermostat(StrategyContext(s0=2.6, vehicle=vehicle))
    eng = vehicle.engine
    for n in (900.0, 1200.0, 1500.0, 2000.0):
        t = np.linspace(0.05, 1.0, 400) * float(eng.t_max(n))
        b = np.asarray(eng.bsfc(np.full(t.size, n), t), dtype=float)
        # the line's BSFC is within 0.5 % of the finest search (the line's grid: 96 torques, 25 rpm)
        assert float(eng.bsfc(n, th.t_opt(n))) <= 1.005 * b.min()
        assert 0.3 * float(eng.t_max(n)) < th.t_opt(n) <= float(eng.t_max(n))


def test_needs_the_vehicle_and_a_valid_band():
    with pytest.raises(ValueError, match='needs the vehicle'):
        make_strategy('thermostat', StrategyContext(s0=2.6))
    with pytest.raises(ValueError, match='soc_low < soc_high'):
        Thermostat(StrategyContext(s0=2.6, vehicle=load_vehicle()), soc_low=0.7, soc_high=0.6)


def test_depleting_electric_then_sustaining_on_the_line(vehicle):
    c = controller(vehicle)
    th = c.strategy.wrapped
    v, gear = 8.0, 3                           # 28.8 km/h in 3rd gear: the engine can run clutched
    n = vehicle.driveline.n_in_rpm(v, gear)
    r = c.step(0.15, 0.0, v, gear, 0.60)
    assert r.t_demand_in > 0 and not r.engine_on and r.t_engine == 0.0 and r.t_motor == pytest.approx(r.t_demand_in)
    # SoC below soc_low: charge sustaining, the engine on its best-BSFC line, the motor charging the surplus
    r = c.step(0.15, 0.0, v, gear, th.soc_low - 0.01)
    assert th.charging and r.engine_on
    assert r.t_engine == pytest.approx(th.t_opt(n)) and r.t_engine > r.t_demand_in
    assert r.t_motor == pytest.approx(r.t_demand_in - r.t_engine) and r.t_motor < 0
    # inside the band it keeps charging (hysteresis) ...
    for _ in range(10):
        r = c.step(0.15, 0.0, v, gear, th.soc_high - 0.01)
    assert th.charging and r.engine_on
    # ... until soc_high; then the engine stops once its minimum on time has passed
    r = c.step(0.15, 0.0, v, gear, th.soc_high + 0.001)
    assert not th.charging
    steps = 0
    while r.engine_on:
        r = c.step(0.15, 0.0, v, gear, th.soc_high + 0.001)
        steps += 1
        assert steps < 1000
    assert r.t_engine == 0.0 and r.t_motor == pytest.approx(r.t_demand_in)


def test_high_demand_runs_the_engine_and_low_speed_is_electric(vehicle):
    c = controller(vehicle)
    th = c.strategy.wrapped
    v, gear = 12.0, 4
    n = vehicle.driveline.n_in_rpm(v, gear)
    r = c.step(0.9, 0.0, v, gear, 0.7)
    assert r.t_demand_in * n * np.pi / 30 > th.p_engine_on_w
    assert r.engine_on and r.t_engine > 0
    # charging requested, but at 1 m/s in 2nd gear the input speed is below idle: electric (forced off)
    c = controller(vehicle)
    r = c.step(0.3, 0.0, 1.0, 2, 0.4)
    assert vehicle.driveline.n_in_rpm(1.0, 2) < vehicle.engine.n_idle_rpm
    assert not r.engine_on and r.t_engine == 0.0 and np.isfinite(r.t_motor)


def test_offline_run_completes_and_is_deterministic(vehicle):
    from hev_experiments.offline import RunSpec, run_offline
    spec = RunSpec(driver='moderate-3', strategy='thermostat', cycle='ccbc', t_end=240.0)
    a = run_offline(spec, vehicle=vehicle)
    b = run_offline(dataclasses.replace(spec), vehicle=vehicle)
    assert a.summary['t_s'] == pytest.approx(240.0)
    assert vehicle.battery.soc_min < a.summary['soc'] < vehicle.battery.soc_max
    assert a.summary['fuel_g'] > 0 and a.summary['engine_starts'] > 0
    assert a.summary == b.summary
    for k in a.trace:
        if isinstance(a.trace[k], np.ndarray):
            np.testing.assert_array_equal(a.trace[k], b.trace[k], err_msg=k)
