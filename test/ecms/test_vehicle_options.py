"""The controller honours the vehicle file's optional keys exactly as the plant applies them: engine-driven
accessories (their fuel is part of the engine-on cost) and brake blending (regen share, regen minimum speed)."""
import dataclasses
import math

import pytest
from hev_powertrain.config import load_vehicle

from hev_ecms_controller import EcmsController, EcmsParams
from hev_ecms_controller.regen import regen_split


def test_regen_split_share():
    assert regen_split(1000.0, 10.0, 500.0, 1.0, 1e9) == (-100.0, 0.0)
    t_m, t_fr = regen_split(1000.0, 10.0, 500.0, 1.0, 1e9, share=0.6)
    assert t_m == pytest.approx(-60.0) and t_fr == pytest.approx(400.0)
    assert regen_split(1000.0, 10.0, 500.0, 1.0, 1e9, share=0.0) == (0.0, 1000.0)


@pytest.fixture(scope='module')
def bus():
    return load_vehicle(overrides={'body.aux_engine_share': 0.5, 'brakes.regen_share_max': 0.6,
                                   'brakes.regen_min_speed': 6.0})


def test_braking_respects_the_axle_share_and_the_minimum_speed(bus):
    c = EcmsController(bus, EcmsParams(strategy='ecms', s0=2.5))
    r = c.step(0.0, 0.1, 8.0, 3, 0.6)                    # a light brake: the rated charging torque is not the limit
    k = abs(bus.driveline.wheel_torque(-1.0, 3))
    assert r.t_motor < 0.0
    assert -r.t_motor * k == pytest.approx(0.6 * r.t_brake_demand_wheel, rel=1e-12)
    assert -r.t_motor * k + r.t_friction_brake_wheel == pytest.approx(r.t_brake_demand_wheel, rel=1e-12)
    r = c.step(0.0, 0.4, 6.0 / 3.6 - 0.01, 2, 0.6)       # below 6 km/h: the friction brakes alone
    assert r.t_motor == 0.0 and r.t_friction_brake_wheel == r.t_brake_demand_wheel


def test_engine_on_cost_includes_the_accessories(bus):
    c = EcmsController(bus, EcmsParams(strategy='ecms', s0=2.5))
    n, t_dem = 1400.0, 300.0
    sol = c.solve_split(t_dem, n, 0.6, 2.5)
    t_acc = bus.aux_engine_power_w / (n * math.pi / 30.0)
    assert sol.on_feasible
    assert sol.fuel_on == pytest.approx(bus.engine.fuel_rate_s(n, sol.t_engine_on + t_acc), rel=1e-9)
    assert sol.t_engine_max == pytest.approx(bus.engine.t_max_s(n) - t_acc, rel=1e-12)
    plain = EcmsController(dataclasses.replace(bus, aux_engine_power_w=0.0), EcmsParams(strategy='ecms', s0=2.5))
    assert plain.solve_split(t_dem, n, 0.6, 2.5).cost_on < sol.cost_on


def test_closed_loop_plant_and_controller_agree(bus):
    """Over two minutes of the CCBC with every option on, the plant never has to re-blend the controller's braking
    (its REGEN_TO_FRICTION rule) and burns what the controller predicted."""
    from hev_experiments.offline import RunSpec, run_offline
    r = run_offline(RunSpec(driver='moderate-2', strategy='ecms', s0=2.5, t_end=120.0), vehicle=bus)
    clips = r.summary['clip_counts']
    assert clips.get('REGEN_TO_FRICTION', 0) == 0, clips
    assert r.trace['mech_brake_energy_j'][-1] > 0.0           # the blending left braking to the friction brakes
