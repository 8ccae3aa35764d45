"""Operating-mode classification of the controller (the contract's classifier at the controller's threshold)."""
import pytest

from hev_ecms_controller import modes
from hev_ecms_controller.config import EcmsParams
from hev_ecms_controller.ecms import EcmsController
from hev_msgs_py.data import OperatingMode as OM


@pytest.mark.parametrize('te,tm,on,mode', [
    (0.0, 0.0, False, OM.IDLE),
    (0.0, 0.0, True, OM.IDLE),
    (0.0, 100.0, False, OM.PURE_ELECTRIC),
    (300.0, 0.0, True, OM.ENGINE_ONLY),
    (300.0, -50.0, True, OM.DRIVING_CHARGING),
    (300.0, 50.0, True, OM.HYBRID),
    (0.0, -200.0, False, OM.REGEN_BRAKING),
    (0.0, -200.0, True, OM.REGEN_BRAKING),      # engine idling clutched while braking
    (300.0, 1e-6, True, OM.ENGINE_ONLY),         # below the torque epsilon
])
def test_classify(te, tm, on, mode):
    assert modes.classify_mode(te, tm, on) == mode


def test_controller_modes(vehicle):
    dl = vehicle.driveline
    g = 3
    v = dl.v_from_n_in(1400.0, g)
    # cheap battery -> pure electric at a moderate demand; dear battery -> engine with charging
    c = EcmsController(vehicle, EcmsParams(s0=1.0, ef_min=0.5, start_penalty_g=0.0, min_off_time_s=0.0))
    r = c.step(0.15, 0.0, v, g, 0.6)
    assert r.mode == OM.PURE_ELECTRIC and not r.engine_on and r.fuel_rate_gps == 0.0
    c = EcmsController(vehicle, EcmsParams(s0=5.0, start_penalty_g=0.0, min_off_time_s=0.0))
    r = c.step(0.15, 0.0, v, g, 0.6)
    assert r.engine_on and r.mode == OM.DRIVING_CHARGING and r.battery_power_w < 0 < r.fuel_rate_gps
    # full throttle beyond the engine's limit -> hybrid
    c = EcmsController(vehicle, EcmsParams(s0=2.6, start_penalty_g=0.0, min_off_time_s=0.0))
    r = c.step(0.9, 0.0, v, g, 0.6)
    assert r.engine_on and r.mode == OM.HYBRID and r.t_motor > 0 and r.t_engine > 0
    # braking
    assert c.step(0.0, 0.3, v, g, 0.6).mode == OM.REGEN_BRAKING
