"""style_recognizer node: synthetic 50 Hz pedal/accel/odom in, one level per simulated second out, identical to the
StyleTracker on the same samples; idle -> 0; NaN samples dropped; an all-NaN period publishes nothing."""
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from hev_msgs_py import convert as C
from hev_msgs_py import topics as T
from hev_msgs_py.data import PedalSample, VehicleMotion
from hev_style_recognizer import model_io
from hev_style_recognizer.defaults import default_model_path
from hev_style_recognizer.node import StyleRecognizerNode
from hev_style_recognizer.tracker import StyleTracker

MS = 1_000_000
S = 1_000_000_000


def synthetic_samples():
    """(stamp, throttle, brake, accel, speed): s0 calm, s1 restless pedal with a few NaN samples, s2 standstill,
    s3 only NaN throttle, s4 calm again, then one sample at 5 s that closes period 4."""
    r = np.random.Generator(np.random.PCG64(11))
    out = []
    for k in range(251):
        t = k * 20 * MS
        sec = k // 50
        if sec in (0, 4):
            thr, brk, acc, v = 0.25 + 0.002 * math.sin(k / 10), 0.0, 0.05, 8.0
        elif sec == 1:
            thr, brk, acc, v = float(np.clip(0.6 + r.normal(0, 0.08), 0, 1)), 0.0, 0.4, 9.0
            if k % 10 == 3:
                thr = math.nan
        elif sec == 2:
            thr, brk, acc, v = 0.0, 0.3, 0.0, 0.0
        elif sec == 3:
            thr, brk, acc, v = math.nan, 0.0, 0.1, 8.0
        else:
            thr, brk, acc, v = 0.25, 0.0, 0.05, 8.0
        out.append((t, thr, brk, acc, v))
    return out


def expected_estimates(model, samples):
    tr = StyleTracker(model)
    out = []
    for t, thr, brk, acc, v in samples:
        p = C.as_received_pedal(PedalSample(t, thr, brk))    # Joy axes are float32 on the wire
        out += tr.add(t, p.throttle, acc, v, p.brake)
    return out, tr


def _qos(topic):
    from hev_msgs_py.qos import qos_for
    return qos_for(topic)


def run_graph(ros, samples, **params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = ros.add(StyleRecognizerNode(context=ros.context, parameter_overrides=overrides))
    src = ros.node('plant_sim')                 # the plant's stand-in (its real node name: a trusted input)
    pubs = {t: src.create_publisher(T.spec(t).msg_class(), t, _qos(t)) for t in (T.PEDAL, T.ACCEL, T.ODOM)}
    got_est, got_lv = [], []
    src.create_subscription(T.spec(T.STYLE_ESTIMATE).msg_class(), T.STYLE_ESTIMATE,
                            lambda m: got_est.append(C.style_estimate_from_msg(m)), _qos(T.STYLE_ESTIMATE))
    src.create_subscription(T.spec(T.STYLE_LEVEL).msg_class(), T.STYLE_LEVEL, lambda m: got_lv.append(m.data),
                            _qos(T.STYLE_LEVEL))
    ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                   and node.contract_pubs[T.STYLE_ESTIMATE].get_subscription_count() > 0
                   and node.contract_pubs[T.STYLE_LEVEL].get_subscription_count() > 0, 10.0, 'discovery')
    joy, acc, odom = (T.spec(t).msg_class()() for t in (T.PEDAL, T.ACCEL, T.ODOM))
    for t, thr, brk, a, v in samples:
        mot = VehicleMotion(t, v, a, 0.0)
        # publish in a mixed order: the node joins by stamp
        pubs[T.ODOM].publish(C.fill_odom(odom, mot))
        pubs[T.PEDAL].publish(C.fill_pedal(joy, PedalSample(t, thr, brk, 0)))
        pubs[T.ACCEL].publish(C.fill_accel(acc, mot))
    return node, got_est, got_lv


def test_one_level_per_simulated_second_equal_to_the_tracker(ros):
    model = model_io.load(default_model_path())
    samples = synthetic_samples()
    want, tr = expected_estimates(model, samples)
    # hand check of the expectation itself: periods 0, 1, 2 and 4 (period 3 has only NaN samples)
    assert [e.stamp_ns for e in want] == [1 * S, 2 * S, 3 * S, 5 * S]
    assert want[2].level == 0                                  # standstill second
    assert want[1].n_samples == 50 - 5 and tr.dropped == 5 + 50
    node, got_est, got_lv = run_graph(ros, samples)
    ros.spin_until(lambda: len(got_est) >= 4 and len(got_lv) >= 4, 15.0, 'four estimates')
    ros.spin_for(0.3)                                          # and nothing else arrives
    assert got_est == want                                     # stamps, levels, Delta P bit-exact, counts
    assert got_lv == [e.level for e in want]
    assert node.tracker.dropped == 55
    assert node.tracker.dropped_by_reason['non-finite'] == 55


def test_levels_follow_a_model_from_a_file_parameter(ros, tmp_path):
    """model_file / period_s parameters: a throttle-only model at T = 0.5 s."""
    from hev_style_recognizer import StyleRecognizer
    r = np.random.Generator(np.random.PCG64(5))
    X = np.r_[r.normal(0.2, 0.05, 2000), r.normal(0.8, 0.05, 2000)].clip(0, 1)[:, None]
    m = StyleRecognizer(features=('throttle',)).fit(X, np.r_[np.zeros(2000), np.ones(2000)])
    path = tmp_path / 'm.json'
    model_io.save(m, path)
    samples = [(k * 20 * MS, 0.8 if (k // 25) % 2 else 0.2, 0.0, 0.0, 5.0) for k in range(101)]
    node, got_est, got_lv = run_graph(ros, samples, model_file=str(path), period_s=0.5, features='throttle')
    ros.spin_until(lambda: len(got_lv) >= 4, 15.0, 'four levels')
    assert [e.stamp_ns for e in got_est] == [500 * MS, 1000 * MS, 1500 * MS, 2000 * MS]
    assert [lv > 0 for lv in got_lv] == [False, True, False, True]


def test_wall_time_source_closes_periods_by_timer(ros):
    samples = [(k * 20 * MS, 0.25, 0.0, 0.05, 8.0) for k in range(10)]
    node, got_est, _ = run_graph(ros, samples, time_source='wall', period_s=0.2)
    ros.spin_until(lambda: len(got_est) >= 1, 10.0, 'a wall-clock period to close')
    assert sum(e.n_samples for e in got_est) <= 10 and got_est[0].stamp_ns % (200 * MS) == 0
    assert got_est[0].stamp_ns > 1_600_000_000 * S              # system time, not the samples' stamps


@pytest.mark.parametrize('params, match', [
    ({'features': 'throttle,accel'}, 'trained on'),
    ({'time_source': 'gps'}, "'time_source'"),
    ({'period_s': -1.0}, 'period_s'),
    ({'period_s': 'fast'}, "'period_s'"),
    ({'model_file': '/nonexistent/model.json'}, 'nonexistent/model.json'),
])
def test_bad_parameters_are_value_errors(ros, params, match):
    with pytest.raises(ValueError, match=match):
        StyleRecognizerNode(context=ros.context, parameter_overrides=[Parameter(k, value=v)
                                                                      for k, v in params.items()])
