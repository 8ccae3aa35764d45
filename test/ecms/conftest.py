"""Fixtures for the ECMS controller tests.

``vehicle``: the project's real vehicle (hev_powertrain.config.load_vehicle()).  ``--ecms-vehicle synthetic``
(an option of test/conftest.py) swaps in a synthetic vehicle built from hev_powertrain's own model classes with plausible city-bus maps
and a non-zero auxiliary load (exercises the aux paths of the SoC window / battery limits)."""
import math

import numpy as np
import pytest


def synthetic_vehicle():
    from hev_powertrain.battery import BatteryModel
    from hev_powertrain.driveline import Driveline, ShiftSchedule
    from hev_powertrain.engine import EngineModel
    from hev_powertrain.maps import Curve1D, Map2D
    from hev_powertrain.motor import MotorModel
    from hev_powertrain.pedal import PedalMap
    from hev_powertrain.vehicle import Vehicle

    q = 42600.0
    n = np.arange(600.0, 2601.0, 100.0)
    tq = np.arange(0.0, 701.0, 25.0)
    full = Curve1D(n, np.interp(n, [600, 1000, 1800, 2600], [350, 600, 600, 459]))
    drag = Curve1D(n, 40.0 + 0.02 * n)
    N, T = np.meshgrid(n, tq, indexing='ij')
    w = N * math.pi / 30
    pf = (40.0 + 0.01 * N) * w                             # friction power (Willans offset)
    eta_i = 0.47 * (1 - 0.12 * ((T - 450) / 450) ** 2) * (1 - 0.06 * ((N - 1400) / 1200) ** 2)
    fuel = (T * w + pf) / (q * eta_i)
    eng = EngineModel(800.0, 2600.0, full, drag, Map2D(n, tq, fuel), q, 0.835)
    nm = np.arange(0.0, 3001.0, 100.0)
    tm = np.arange(-1000.0, 1001.0, 25.0)
    NM, TM = np.meshgrid(nm, tm, indexing='ij')
    eta = np.clip(0.95 - 0.10 * (TM / 1000) ** 2 - 0.12 * np.exp(-NM / 400) - 0.05 * (NM / 3000) ** 2,
                  0.75, 0.95)
    mot = MotorModel(650.0, 150e3, 3000.0, 2600.0, 1.5, Map2D(nm, tm, eta))
    soc = np.linspace(0, 1, 11)
    bat = BatteryModel(70.0, Curve1D(soc, 600 + 100 * soc), Curve1D(soc, 0.12 + 0 * soc),
                       Curve1D(soc, 0.10 + 0 * soc), 0.3, 0.8, 350.0, 250.0, 520.0, 760.0)
    dl = Driveline((6.25, 3.583, 2.22, 1.36, 1.0, 0.74), 6.17, 0.95, 0.5715)
    thr = np.array([0.0, 1.0])
    up = {k: Curve1D(thr, np.array([10.0, 20.0]) * (k - 1)) for k in range(2, 6)}
    down = {k: Curve1D(thr, np.array([7.0, 14.0]) * (k - 2) + 1) for k in range(3, 7)}
    sh = ShiftSchedule(up, down, 2, 6, 2)
    ped = PedalMap(eng, mot, dl, 18000.0, 0.5715, 800.0, 5.0)
    return Vehicle(mass_kg=18000.0, g=9.81, rho_air=1.2, f_roll=0.01, cd=0.65, frontal_area_m2=6.73,
                   wheel_radius_m=0.5715, delta_rot=1.04, aux_power_w=4000.0, engine=eng, motor=mot,
                   battery=bat, driveline=dl, shift=sh, pedal=ped, source='<synthetic test vehicle>')


@pytest.fixture(scope='session')
def vehicle(pytestconfig):
    if pytestconfig.getoption('--ecms-vehicle') == 'synthetic':
        return synthetic_vehicle()
    from hev_powertrain.config import load_vehicle
    return load_vehicle()
