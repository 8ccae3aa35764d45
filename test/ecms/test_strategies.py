"""EF strategies (Eq. 29, Eq. 30, Fig. 14) and the derived s0."""
import math

import numpy as np
import pytest

from hev_ecms_controller.config import EcmsParams
from hev_ecms_controller.ecms import EcmsController
from hev_ecms_controller.strategies import (STRATEGIES, ConstantEF, SocFeedbackEF, StyleEF, StyleSocEF,
                                            derive_s0, make_strategy)


def test_fig14_example():
    # Fig. 14: lambda = 0.15, s0 = 2.6: S = -1 -> 2.45, S = +1 -> 2.75 (Eq. 30)
    st = make_strategy('aecms_style', 2.6, lam=0.15)
    assert isinstance(st, StyleEF)
    assert st.ef(0.6, -1) == pytest.approx(2.45, abs=1e-12)
    assert st.ef(0.6, 1) == pytest.approx(2.75, abs=1e-12)
    assert st.ef(0.6, 0) == pytest.approx(2.6, abs=1e-12)
    assert st.ef(0.6, 3) == pytest.approx(3.05, abs=1e-12)
    # style-only: SoC has no effect
    assert st.ef(0.35, -1) == st.ef(0.75, -1)


def test_constant():
    st = make_strategy('ecms', 2.5)
    assert isinstance(st, ConstantEF)
    for soc in (0.3, 0.6, 0.8):
        for lvl in (-3, 0, 3):
            assert st.ef(soc, lvl) == 2.5


def test_soc_feedback_sign_and_value():
    st = make_strategy('aecms_soc', 2.6, k=2.0, soc_ref=0.6)
    assert isinstance(st, SocFeedbackEF)
    assert st.ef(0.5, 0) == pytest.approx(2.6 + 2.0 * 0.1)    # SoC below ref -> EF rises (Eq. 29)
    assert st.ef(0.7, 0) == pytest.approx(2.6 - 2.0 * 0.1)
    assert st.ef(0.6, 3) == pytest.approx(2.6)                # level ignored
    assert st.ef(0.4, 0) > st.ef(0.5, 0) > st.ef(0.6, 0) > st.ef(0.7, 0)


def test_style_soc_extension_and_clamp():
    st = make_strategy('aecms_style_soc', 2.6, lam=0.15, k=2.0, soc_ref=0.6)
    assert isinstance(st, StyleSocEF)
    assert st.ef(0.5, -1) == pytest.approx(2.6 - 0.15 + 0.2)
    hi = make_strategy('aecms_style_soc', 2.6, lam=0.15, k=40.0, ef_max=4.0)
    assert hi.ef(0.0, 3) == 4.0
    assert hi.ef(1.0, -3) == 0.5


def test_unknown_strategy_and_bad_numbers():
    with pytest.raises(ValueError, match='unknown strategy'):
        make_strategy('ecms2', 2.6)
    with pytest.raises(ValueError):
        make_strategy('ecms', math.nan)
    assert set(STRATEGIES) == {'ecms', 'aecms_soc', 'aecms_style', 'aecms_style_soc'}


def test_derived_s0_formula(vehicle):
    s0, info = derive_s0(vehicle, vehicle.engine.fuel_lhv_j_per_g)
    eta_e = info['eta_engine_best']
    assert eta_e == pytest.approx(3.6e6 / (info['bsfc_min_g_per_kwh'] * vehicle.engine.fuel_lhv_j_per_g))
    assert s0 == pytest.approx(1.0 / (eta_e * info['eta_motor_gen_mean']))
    # a modern diesel (BSFC_min ~195-215 g/kWh) and a PMSM (~0.85-0.95) land in the paper's range
    assert 0.38 < eta_e < 0.46
    assert 2.2 < s0 < 3.0
    # the best BSFC is really the map minimum over its loaded region (brute check on a grid)
    n = np.linspace(vehicle.engine.n_idle_rpm, vehicle.engine.n_max_rpm, 40)
    t = np.linspace(0.05, 1.0, 40)[None, :] * vehicle.engine.t_max(n)[:, None]
    b = vehicle.engine.bsfc(np.repeat(n, 40), t.ravel())
    assert info['bsfc_min_g_per_kwh'] <= b.min() + 0.5


def test_controller_uses_strategy_and_levels(vehicle):
    c = EcmsController(vehicle, EcmsParams(strategy='aecms_style', s0=2.6, lambda_style=0.15))
    assert c.s0 == 2.6
    r = c.step(0.2, 0.0, 8.0, 3, 0.6, style_level=-1)
    assert r.ef == pytest.approx(2.45)
    r = c.step(0.2, 0.0, 8.0, 3, 0.6)           # no new level: held
    assert r.ef == pytest.approx(2.45)
    r = c.step(0.2, 0.0, 8.0, 3, 0.6, style_level=1)
    assert r.ef == pytest.approx(2.75)
    r = c.step(0.2, 0.0, 8.0, 3, 0.6, style_level=float('nan'))   # rejected -> held
    assert r.ef == pytest.approx(2.75) and r.input_rejected
    d = EcmsController(vehicle, EcmsParams(strategy='ecms'))
    assert d.s0 == pytest.approx(derive_s0(vehicle, d.q_lhv)[0])
