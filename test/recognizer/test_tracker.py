"""StyleTracker (Eq. 25 online): periods in integer ns, idle, dropped samples, empty periods, derived features."""
import math

import numpy as np
import pytest

from hev_msgs_py.data import StyleEstimate
from hev_style_recognizer import StyleRecognizer
from hev_style_recognizer.tracker import FeatureExtractor, StyleTracker

MS = 1_000_000
S = 1_000_000_000


def _rng(seed):
    return np.random.Generator(np.random.PCG64(seed))


@pytest.fixture(scope='module')
def model():
    """Throttle/accel model: aggressive = high throttle, larger accelerations."""
    r = _rng(7)
    n = 3000
    xm = np.column_stack([r.normal(0.2, 0.08, n).clip(0, 1), r.normal(0.0, 0.2, n)])
    xa = np.column_stack([r.normal(0.7, 0.1, n).clip(0, 1), r.normal(0.3, 0.4, n)])
    return StyleRecognizer().fit(np.vstack([xm, xa]), np.r_[np.zeros(n, int), np.ones(n, int)])


@pytest.fixture(scope='module')
def rate_model():
    r = _rng(8)
    n = 3000
    xm = np.column_stack([r.normal(0.2, 0.08, n).clip(0, 1), r.normal(-1.5, 0.3, n)])
    xa = np.column_stack([r.normal(0.4, 0.1, n).clip(0, 1), r.normal(-0.3, 0.3, n)])
    return StyleRecognizer(features=('throttle', 'log_pedal_rate')).fit(
        np.vstack([xm, xa]), np.r_[np.zeros(n, int), np.ones(n, int)])


def expected(model, rows):
    """Hand-computed Eq. 25: level of the mean of the rows (J features)."""
    mean = np.mean(np.asarray(rows, float), axis=0)
    dp = float(model.delta_p(mean[None])[0])
    return dp, model.level_from_delta_p(dp)


def feed(tr, samples):
    out = []
    for s in samples:
        out += tr.add(*s)
    return out


def test_periods_are_half_open_integer_ns_intervals_stamped_at_their_end(model):
    tr = StyleTracker(model, period_s=1.0)
    # 50 Hz from t = 0: period 0 = stamps 0..980 ms, the sample at exactly 1 s opens period 1
    thr = [0.2 + 0.005 * (k % 7) for k in range(150)]
    acc = [0.01 * ((k % 5) - 2) for k in range(150)]
    out = feed(tr, [(k * 20 * MS, thr[k], acc[k], 8.0) for k in range(150)])
    assert [e.stamp_ns for e in out] == [1 * S, 2 * S]       # period 2 still open (no later sample yet)
    dp0, lv0 = expected(model, list(zip(thr[:50], acc[:50])))
    assert out[0] == StyleEstimate(1 * S, lv0, dp0, 50)
    dp1, lv1 = expected(model, list(zip(thr[50:100], acc[50:100])))
    assert out[1] == StyleEstimate(2 * S, lv1, dp1, 50)
    assert lv0 < 0 and lv1 < 0                               # moderate-like samples -> negative levels
    assert tr.current_period == 2


def test_boundary_sample_one_ns_before_and_at_the_boundary(model):
    tr = StyleTracker(model, period_s=1.0)
    assert tr.add(999_999_999, 0.8, 0.5, 5.0) == []          # still period 0
    assert tr.add(S - 1 + 1, 0.8, 0.5, 5.0) != []              # exactly 1 s closes period 0
    tr2 = StyleTracker(model, period_s=0.5)
    assert tr2.T_ns == 500 * MS
    tr2.add(0, 0.8, 0.5, 5.0)
    out = tr2.add(500 * MS, 0.8, 0.5, 5.0)
    assert out[0].stamp_ns == 500 * MS and out[0].n_samples == 1
    assert out[0].level > 0


def test_idle_period_gives_level_zero_but_reports_delta_p(model):
    tr = StyleTracker(model)                                 # model's idle threshold 0.5 m/s
    out = feed(tr, [(k * 20 * MS, 0.7, 0.3, 0.3) for k in range(51)])
    assert len(out) == 1 and out[0].level == 0 and out[0].n_samples == 50
    assert out[0].delta_p == pytest.approx(expected(model, [(0.7, 0.3)])[0], abs=0)
    # the idle rule is on the MEAN speed: 0.3 and 0.8 m/s average to 0.55 > 0.5 -> not idle
    tr = StyleTracker(model)
    out = feed(tr, [(k * 20 * MS, 0.7, 0.3, 0.3 if k % 2 else 0.8) for k in range(51)])
    assert out[0].level > 0
    # explicit threshold overrides the model's
    tr = StyleTracker(model, idle_speed_mps=1.0)
    out = feed(tr, [(k * 20 * MS, 0.7, 0.3, 0.8) for k in range(51)])
    assert out[0].level == 0


def test_hostile_samples_are_dropped_counted_and_change_nothing(model):
    good = [(k * 20 * MS, 0.25, 0.05, 6.0) for k in range(50)]
    bad_values = [(math.nan, 0.0, 6.0), (0.2, math.inf, 6.0), (1.5, 0.0, 6.0), (-0.1, 0.0, 6.0), (0.2, 10.5, 6.0),
                  (0.2, -11.0, 6.0), (0.2, 0.0, -1.0), (0.2, 0.0, 51.0), (0.2, 0.0, math.nan)]
    samples = list(good)
    for i, (t, a, v) in enumerate(bad_values):
        samples.insert(5 + 3 * i, (good[5 + 3 * i][0] + 1 * MS, t, a, v))   # interleaved, distinct stamps
    samples.append((30 * MS, 0.9, 3.0, 6.0))               # stale: earlier than the previous sample
    samples.append((1 * S, 0.25, 0.05, 6.0))
    tr = StyleTracker(model)
    # brake out of range is dropped too
    out = feed(tr, samples[:-1]) + tr.add(2 * MS + 999 * MS, 0.2, 0.0, 6.0, 1.5) + tr.add(*samples[-1])
    assert tr.dropped == len(bad_values) + 2
    assert tr.dropped_by_reason == {'non-finite': 3, 'out-of-range': 7, 'stale': 1, 'overflow': 0}
    assert out == [StyleEstimate(1 * S, *expected(model, [(0.25, 0.05)])[::-1], 50)]


def test_period_without_valid_samples_emits_nothing_and_skipped_periods_emit_nothing(model):
    tr = StyleTracker(model)
    out = feed(tr, [(k * 20 * MS, 0.7, 0.3, 5.0) for k in range(50)])          # period 0
    out += feed(tr, [(S + k * 20 * MS, math.nan, 0.3, 5.0) for k in range(50)])  # period 1: only NaN
    out += feed(tr, [(2 * S + k * 20 * MS, 0.7, 0.3, 5.0) for k in range(50)])  # period 2
    out += tr.add(7 * S + 500 * MS, 0.7, 0.3, 5.0)                             # jump: periods 3..6 empty
    assert [e.stamp_ns for e in out] == [1 * S, 3 * S]
    assert tr.dropped == 50
    out = tr.add(8 * S, 0.2, 0.0, 5.0)
    assert [e.stamp_ns for e in out] == [8 * S] and out[0].n_samples == 1


def test_advance_closes_the_period_when_the_clock_reaches_its_end(model):
    tr = StyleTracker(model)
    tr.add(100 * MS, 0.7, 0.3, 5.0, assign_ns=10 * S + 100 * MS)
    tr.add(120 * MS, 0.7, 0.3, 5.0, assign_ns=10 * S + 900 * MS)
    assert tr.advance(10 * S + 999 * MS) == []
    out = tr.advance(11 * S)
    assert len(out) == 1 and out[0].stamp_ns == 11 * S and out[0].n_samples == 2
    assert tr.advance(12 * S) == []                        # nothing collected since
    assert tr.flush() == []


def test_tracker_equals_the_estimators_batch_levels(model):
    r = _rng(3)
    n = 50 * 40
    X = np.column_stack([r.random(n), r.normal(0, 0.5, n)])
    speed = np.where(np.arange(n) // 50 % 7 == 3, 0.2, 8.0)   # every 7th second idle
    tr = StyleTracker(model)
    out = feed(tr, [(k * 20 * MS, X[k, 0], X[k, 1], speed[k]) for k in range(n)]) + tr.flush()
    batch = model.levels(X.reshape(40, 50, 2), speed.reshape(40, 50))
    assert [e.level for e in out] == batch.tolist()
    assert sum(e.level == 0 for e in out) == 6


def test_log_pedal_rate_from_consecutive_accepted_samples(rate_model):
    fx = FeatureExtractor(('throttle', 'log_pedal_rate', 'log_jerk'))
    r0 = fx.push(0, 0.2, 0.1, 5.0, 0.0)
    assert r0[0] == 0.2 and math.isnan(r0[1]) and math.isnan(r0[2])     # no predecessor
    r1 = fx.push(20 * MS, 0.3, 0.2, 5.0, 0.0)
    assert r1[1] == pytest.approx(math.log10(0.1 / 0.02 + 0.01), rel=1e-12)
    assert r1[2] == pytest.approx(math.log10(0.1 / 0.02 + 0.01), rel=1e-12)
    assert fx.push(30 * MS, math.nan, 0.2, 5.0) is None                  # dropped: not a predecessor
    r2 = fx.push(60 * MS, 0.0, 0.2, 5.0, 0.1)                            # pedal axis 0.3 -> -0.1 in 40 ms
    assert r2[1] == pytest.approx(math.log10(0.4 / 0.04 + 0.01), rel=1e-12)
    assert r2[2] == pytest.approx(math.log10(0.01), rel=1e-12)           # constant accel: the floor
    r3 = fx.push(60 * MS + 101 * MS, 0.0, 0.2, 5.0, 0.1)                 # gap > 0.1 s: undefined
    assert math.isnan(r3[1])
    # in the tracker the first sample (NaN rate) is kept but not valid: 49 valid samples in period 0
    tr = StyleTracker(rate_model)
    out = feed(tr, [(k * 20 * MS, 0.2 + 0.01 * (k % 2), 0.0, 5.0) for k in range(51)])
    assert out[0].n_samples == 49
    dp, lv = expected(rate_model, [(0.2 + 0.01 * (k % 2), math.log10(0.01 / 0.02 + 0.01)) for k in range(1, 50)])
    assert out[0].delta_p == pytest.approx(dp, rel=1e-12) and out[0].level == lv


def test_bad_configuration_is_a_value_error(model):
    with pytest.raises(ValueError, match='period_s'):
        StyleTracker(model, period_s=0.0)
    with pytest.raises(ValueError, match='period_s'):
        StyleTracker(model, period_s=math.nan)
    with pytest.raises(ValueError, match='idle_speed_mps'):
        StyleTracker(model, idle_speed_mps=-1.0)
    with pytest.raises(ValueError, match="trained on 'throttle,accel'"):
        StyleTracker(model, features='accel,throttle')
    with pytest.raises(ValueError, match='unknown feature'):
        StyleTracker(model, features='throttle,pedal_mood')
    assert StyleTracker(model, features=' throttle , accel ').features == ('throttle', 'accel')
    with pytest.raises(ValueError, match='not fitted'):
        StyleTracker(StyleRecognizer())


def test_a_flood_of_samples_in_one_period_is_capped(model, monkeypatch):
    """A hostile publisher sending many distinct stamps inside one period: the period keeps at most
    MAX_PERIOD_SAMPLES (the rest counted as 'overflow'), and its estimate is that of the kept samples."""
    import hev_style_recognizer.tracker as trk
    monkeypatch.setattr(trk, 'MAX_PERIOD_SAMPLES', 50)
    tr = StyleTracker(model)
    flood = [(k * MS, 0.25, 0.05, 6.0) for k in range(1, 1000)]          # 999 samples in period 0
    out = feed(tr, flood) + tr.add(1 * S, 0.25, 0.05, 6.0)
    assert tr.dropped_by_reason['overflow'] == 999 - 50
    assert out == [StyleEstimate(1 * S, *expected(model, [(0.25, 0.05)])[::-1], 50)]
