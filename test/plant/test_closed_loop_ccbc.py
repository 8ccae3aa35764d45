"""Full-CCBC closed loop (shipped vehicle, shipped drivers, engine-only controller).

One offline run per shipped driver (about 1-2 s each), shared by all checks of this module:
tracking (distance within 3 % of the cycle's 5.90 km), no collision, style shares of moving time,
a Fig. 10-like comparison of the aggressive and moderate samples, and bit-identical reruns.
"""
import numpy as np
import pytest
from hev_powertrain.config import load_vehicle

from hev_plant_sim.controllers import engine_only_controller
from hev_plant_sim.cycle import load_cycle
from hev_plant_sim.drivers import load_driver
from hev_plant_sim.sim import run_offline

pytestmark = pytest.mark.slow

# shipped drivers -> aggressive share of moving time (config/drivers.yaml; the paper's five drivers:
# 87.01 / 72.37 / 66.59 % moderate, 73.05 / 61.65 % aggressive; pure-style training drivers)
AGGRESSIVE_SHARE = {
    'moderate-1': 0.13, 'moderate-2': 0.28, 'moderate-3': 0.33, 'aggressive-1': 0.73, 'aggressive-2': 0.62,
    'train-moderate-a': 0.0, 'train-moderate-b': 0.0, 'train-aggressive-a': 1.0, 'train-aggressive-b': 1.0,
}
MOVING = 0.1   # m/s, the drivers' moving threshold


@pytest.fixture(scope='module')
def setup():
    veh = load_vehicle()
    return veh, load_cycle('ccbc')


@pytest.fixture(scope='module')
def traces(setup):
    veh, cyc = setup
    return {name: run_offline(veh, cyc, load_driver(name), engine_only_controller(veh))
            for name in AGGRESSIVE_SHARE}


@pytest.mark.parametrize('name', sorted(AGGRESSIVE_SHARE))
def test_tracks_the_lead_without_collision(traces, setup, name):
    _, cyc = setup
    tr = traces[name]
    assert cyc.total_distance == pytest.approx(5898.0, abs=1.0)
    assert len(tr['time']) == 65650 and tr['time'][-1] == pytest.approx(cyc.duration)
    assert abs(tr['distance'][-1] - cyc.total_distance) <= 0.03 * cyc.total_distance
    assert tr['gap'].min() > 0.0
    assert np.all(tr['speed'] >= 0.0)
    assert np.all(np.isfinite(tr['throttle'])) and np.all(np.isfinite(tr['accel']))
    assert np.count_nonzero(tr['clip_flags']) == 0      # the engine-only controller stays in limits
    # caught up with the lead, which stands still from 1304 s on (the slowest moderate drivers of the
    # engine-only bus are still rolling in at walking pace at 1313 s)
    assert tr['gap'][-1] < 30.0 and tr['speed'][-1] < 5.0


@pytest.mark.parametrize('name', sorted(AGGRESSIVE_SHARE))
def test_style_share_of_moving_time(traces, name):
    tr = traces[name]
    moving = tr['speed'] > MOVING
    share = np.mean(tr['style'][moving] == 1)
    assert share == pytest.approx(AGGRESSIVE_SHARE[name], abs=0.05)


def _pooled(traces, names):
    agg, mod = {'throttle': [], 'accel': []}, {'throttle': [], 'accel': []}
    for n in names:
        tr = traces[n]
        mv = tr['speed'] > MOVING
        for k in agg:
            agg[k].append(tr[k][mv & (tr['style'] == 1)])
            mod[k].append(tr[k][mv & (tr['style'] == 0)])
    return ({k: np.concatenate(v) for k, v in agg.items()}, {k: np.concatenate(v) for k, v in mod.items()})


@pytest.mark.parametrize('names', [
    ('train-moderate-a', 'train-moderate-b', 'train-aggressive-a', 'train-aggressive-b'),
    ('moderate-1', 'moderate-2', 'moderate-3', 'aggressive-1', 'aggressive-2'),
])
def test_fig10_aggressive_samples_are_wider(traces, names):
    agg, mod = _pooled(traces, names)
    assert np.std(agg['throttle']) > 1.2 * np.std(mod['throttle'])
    assert np.std(agg['accel']) > np.std(mod['accel'])
    # aggressive drivers press further and brake harder
    assert np.percentile(agg['throttle'], 95) > np.percentile(mod['throttle'], 95)
    assert np.percentile(agg['accel'], 1) < np.percentile(mod['accel'], 1)


def test_mixed_drivers_are_wider_within_their_aggressive_spells(traces):
    for n in ('moderate-2', 'moderate-3', 'aggressive-1', 'aggressive-2'):
        agg, mod = _pooled(traces, [n])
        assert np.std(agg['throttle']) > np.std(mod['throttle']), n


def test_same_seed_bit_identical(traces, setup):
    veh, cyc = setup
    full = traces['aggressive-1']
    short = run_offline(veh, cyc, load_driver('aggressive-1'), engine_only_controller(veh), t_end=300.0)
    n = len(short['time'])
    assert n == 15000
    for k, v in short.items():
        if k == 'dt':
            continue
        assert np.array_equal(v, full[k][:n]), k
