"""The vehicle file's optional keys in the plant: engine-driven accessories and brake blending.

Numbers by hand on the synthetic bus of plant_helpers (fuel 0.5 g/s + 0.01 g/s per N·m, 40 N·m drag, 600 N·m
full load, driveline efficiency 0.92)."""
import dataclasses
import math

import pytest
from plant_helpers import ETA, FINAL, FUEL_IDLE, FUEL_PER_NM, RATIOS, make_vehicle, rpm

from hev_plant_sim.plant import CLIP_ENGINE_MAX, REGEN_TO_FRICTION, Plant, PlantCommand


def _plant(**kw):
    veh = dataclasses.replace(make_vehicle(), **kw)
    p = Plant(veh, allow_soc_outside_window=True)
    return p


def test_engine_driven_accessories_load_the_running_engine_only():
    p = _plant(aux_power_w=1000.0, aux_engine_power_w=8000.0)
    p.reset(speed=8.0, gear=3)
    n = rpm(8.0, 3)
    t_acc = 8000.0 / (n * math.pi / 30.0)
    out = p.step(PlantCommand(200.0, 0.0, 0.0, True), 0.3)
    assert out.t_engine == 200.0                                       # clutch torque as commanded
    assert out.fuel_rate_gps == pytest.approx(FUEL_IDLE + FUEL_PER_NM * (200.0 + t_acc), rel=1e-12)
    assert out.battery_power == pytest.approx(1000.0)                  # only the electric part from the battery
    assert p.energy['aux_engine_j'] == pytest.approx(8000.0 * 0.02)
    # the accessories take their torque off the crankshaft first: the clutch gets at most T_max - T_acc
    out = p.step(PlantCommand(600.0, 0.0, 0.0, True), 0.3)
    assert out.t_engine == pytest.approx(600.0 - 8000.0 / (out.n_engine * math.pi / 30.0), rel=1e-12)
    assert out.clip_flags & CLIP_ENGINE_MAX
    # engine off: no accessory fuel, no accessory energy
    e0 = p.energy['aux_engine_j']
    out = p.step(PlantCommand(0.0, 50.0, 0.0, False), 0.3)
    assert out.fuel_rate_gps == 0.0 and p.energy['aux_engine_j'] == e0


def test_without_the_optional_keys_nothing_changes():
    veh = make_vehicle()
    assert (veh.aux_engine_power_w, veh.regen_share_max, veh.regen_min_speed_mps) == (0.0, 1.0, 0.0)
    p = Plant(veh)
    assert not p._blend_rule


def test_brake_blending_share_moves_the_excess_to_the_friction_brakes():
    p = _plant(regen_share_max=0.6)
    p.reset(speed=10.0, gear=4)
    k = RATIOS[3] * FINAL / ETA                          # wheel torque per N·m of motor braking (reverse flow)
    out = p.step(PlantCommand(0.0, -400.0, 1000.0, False), 0.0)
    total = 400.0 * k + 1000.0
    assert out.clip_flags & REGEN_TO_FRICTION
    assert -out.t_motor * k == pytest.approx(0.6 * total, rel=1e-12)          # the axle's share
    assert -out.t_motor * k + out.t_friction_brake_wheel == pytest.approx(total, rel=1e-12)   # nothing lost
    # within the share: untouched
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(0.0, -100.0, 2000.0, False), 0.0)
    assert out.t_motor == -100.0 and out.t_friction_brake_wheel == 2000.0
    assert not out.clip_flags & REGEN_TO_FRICTION
    # driving-charging (engine driving, motor generating) is not braking: the rule does not apply
    p.reset(speed=10.0, gear=4)
    out = p.step(PlantCommand(300.0, -200.0, 0.0, True), 0.3)
    assert out.t_motor == -200.0


def test_no_regeneration_below_the_minimum_speed():
    p = _plant(regen_min_speed_mps=2.0)
    p.reset(speed=1.5, gear=2)
    out = p.step(PlantCommand(0.0, -100.0, 500.0, False), 0.0)
    k = RATIOS[1] * FINAL / ETA
    assert out.t_motor == 0.0
    assert out.t_friction_brake_wheel == pytest.approx(500.0 + 100.0 * k, rel=1e-12)
    assert out.clip_flags & REGEN_TO_FRICTION
    p.reset(speed=2.5, gear=2)
    out = p.step(PlantCommand(0.0, -100.0, 500.0, False), 0.0)
    assert out.t_motor == -100.0
