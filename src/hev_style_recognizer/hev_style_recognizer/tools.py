"""Command-line tools: ``hev-style-train`` (fit a model from labelled data) and ``hev-style-eval`` (score it).

Inputs (both tools, any mix):

* ``PATH.csv`` -- columns ``throttle, accel, speed`` and ``label`` (0/1 or moderate/aggressive, -1 = unknown),
  optional ``t`` (seconds; default: 50 Hz from 0) and ``brake`` (default 0);
* a rosbag2 MCAP bag (directory or ``.mcap`` file) recorded from the graph: the pedal, accel and odom topics of
  the contract, joined by stamp exactly as the node joins them; labels from ``Joy.buttons[0]`` (ground truth);
* ``PATH:aggressive`` / ``PATH:moderate`` -- the same with every sample labelled so;
* ``--driver NAME`` (repeatable, shell-style patterns such as ``'train-*'`` allowed) -- the named driver of
  config/drivers.yaml simulated offline on the CCBC in the graph's closed loop (:func:`closed_loop_samples`:
  ``hev_plant_sim.loop.PlantLoop`` + the ECMS core, strategy 'ecms'), giving exactly the samples the
  style_recognizer node receives (pedal of stamp k as carried by Joy, float32, with the acceleration and speed
  of stamp k); deterministic (the driver's own seed).

Regenerate the shipped default model bit-identically (test_style_tools.py checks this)::

    hev-style-train --driver 'train-*' -o config/style_model.json

Feature choice of the shipped model (``DEFAULT_FEATURES``): the paper's throttle and acceleration plus
``log_pedal_rate`` (see :mod:`.tracker`).  Why: the project's target is >= 90 % moderate and >= 85 % aggressive
seconds on the five held-out drivers.  With the driver model of config/drivers.yaml (aggressive style:
action-point following, i.e. gas/brake oscillation around the lead and hard launches, which gives the wide
aggressive throttle and acceleration distributions of the paper's Fig. 10) the paper's two features reach
97.3 % moderate / 82.4 % aggressive seconds (paper: 87.01 / 69.61 %), short of the 85 %: the misread aggressive
seconds are mostly those that straddle a gas/brake switch (their 1-s means look calm) and (near-)full-throttle
seconds with only 0.1-0.4 m/s^2 of acceleration (the entropy weights give accel ~0.8 of the vote).  ``log_pedal_rate``
(pedal activity and jerk are established aggressiveness indicators, e.g. Murphey et al., "Driver's style
classification using jerk analysis", IEEE CIVVS 2009) lifts this to 97.6 % / 86.6 %.  The paper's pair stays
available: ``--features throttle,accel``.

Errors in the inputs (missing file, corrupt bag, unknown driver, bad label suffix, bad CSV) print one line
``<tool>: error: ...`` and exit with status 2.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import model_io
from .defaults import default_model_path
from .estimator import CLASSES, LEVELS, StyleRecognizer
from .report import format_table
from .tracker import (ACCEL_ABS_MAX, BRAKE_RANGE, SPEED_RANGE, THROTTLE_RANGE, FeatureExtractor, StyleTracker,
                      check_feature_names)

#: Features of the shipped model (see module docstring for why pedal rate is added to the paper's pair:
#: held-out accuracy 97.6 / 86.6 % with it, 97.3 / 82.4 % with throttle,accel alone).
DEFAULT_FEATURES = ('throttle', 'accel', 'log_pedal_rate')
#: The paper's five evaluation drivers (Tables III-V), held out from training.
DEFAULT_EVAL_DRIVERS = ('moderate-1', 'moderate-2', 'moderate-3', 'aggressive-1', 'aggressive-2')
#: Sample period when a CSV has no time column: the contract's 50 Hz.
CSV_DEFAULT_DT_NS = 20_000_000
LABEL_NAMES = {'moderate': 0, 'aggressive': 1}
HIST_LEVELS = (-3, -2, -1, 0, 1, 2, 3)


class InputError(ValueError):
    """A user mistake in the tools' inputs (the message is printed as one line)."""


@dataclass
class Recording:
    """Samples of one input in time order: stamps [ns], pedals, accel [m/s^2], speed [m/s], label (-1 unknown)."""
    name: str
    stamp_ns: np.ndarray
    throttle: np.ndarray
    brake: np.ndarray
    accel: np.ndarray
    speed: np.ndarray
    label: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self):
        return int(self.stamp_ns.size)


def _f32(a):
    """Pedal values as they arrive through sensor_msgs/Joy (float32 axes)."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


# --------------------------------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------------------------------
def parse_source(spec: str):
    """'path' | 'path:aggressive' | 'path:moderate' -> (path, label or None)."""
    if ':' in spec and not os.path.exists(spec):
        head, tail = spec.rsplit(':', 1)
        if tail in LABEL_NAMES:
            return head, LABEL_NAMES[tail]
        if os.path.exists(head):
            raise InputError(f'{spec}: bad label suffix {tail!r}, expected ":aggressive" or ":moderate"')
    return spec, None


def load_source(spec: str) -> Recording:
    path, label = parse_source(spec)
    if not os.path.exists(path):
        raise InputError(f'{path}: no such file or bag directory')
    if os.path.isdir(path) or path.lower().endswith('.mcap'):
        rec = load_bag(path, label)
    elif path.lower().endswith('.csv'):
        rec = load_csv(path, label)
    else:
        raise InputError(f'{path}: unsupported input, expected a .csv file, a bag directory or a .mcap file')
    if len(rec) == 0:
        raise InputError(f'{path}: no samples')
    return rec


def _parse_label(text, path, line):
    t = text.strip().lower()
    if t in LABEL_NAMES:
        return LABEL_NAMES[t]
    try:
        v = float(t)
    except ValueError:
        v = math.nan
    if v in (0.0, 1.0, -1.0):
        return int(v)
    raise InputError(f"{path}: line {line}: column 'label': got {text!r}, expected 0/moderate, 1/aggressive "
                     f'or -1 (unknown)')


#: CSV columns checked by load_csv: (low, high, what), the tracker's validity limits (tracker.py)
_CSV_RANGES = {
    'throttle': (*THROTTLE_RANGE, 'pedal fraction'),
    'brake': (*BRAKE_RANGE, 'pedal fraction'),
    'accel': (-ACCEL_ABS_MAX, ACCEL_ABS_MAX, 'm/s^2'),
    'speed': (*SPEED_RANGE, 'm/s'),
}


def load_csv(path, label=None) -> Recording:
    """CSV with a header row; see the module docstring for the columns."""
    import csv
    try:
        with open(path, newline='', encoding='utf-8') as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f'{path}: cannot read: {exc}') from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith('#')]
    if not rows:
        raise InputError(f'{path}: empty CSV (expected a header row throttle,accel,speed,label)')
    header = [h.strip().lower() for h in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    need = ['throttle', 'accel', 'speed'] + ([] if label is not None else ['label'])
    missing = [c for c in need if c not in col]
    if missing:
        raise InputError(f'{path}: missing column(s) {missing} in header {header}'
                         + (" (or give the label as PATH:aggressive / PATH:moderate)" if missing == ['label']
                            else ''))
    n = len(rows) - 1
    data = {k: np.empty(n) for k in ('t', 'throttle', 'brake', 'accel', 'speed')}
    lab = np.empty(n, dtype=np.int8)
    for i, r in enumerate(rows[1:]):
        line = i + 2
        if len(r) < len(header):
            raise InputError(f'{path}: line {line}: expected {len(header)} columns, got {len(r)}')
        for k in ('t', 'throttle', 'brake', 'accel', 'speed'):
            if k in col:
                try:
                    data[k][i] = float(r[col[k]])
                except ValueError:
                    raise InputError(f"{path}: line {line}: column '{k}': got {r[col[k]]!r}, expected a number") \
                        from None
        lab[i] = label if label is not None else _parse_label(r[col['label']], path, line)
    # the tracker's validity limits: a value outside them is a unit or column mistake in the user's data, not a
    # sample to drop silently
    for k, (lo, hi, what) in _CSV_RANGES.items():
        if k in col and n:
            v = data[k]
            bad = ~(np.isfinite(v) & (v >= lo) & (v <= hi))
            if np.any(bad):
                i = int(np.argmax(bad))
                raise InputError(f"{path}: line {i + 2}: column '{k}': got {rows[i + 1][col[k]].strip()!r}, expected "
                                 f'a finite number in [{lo:g}, {hi:g}] ({what})')
    if 't' in col:
        if not np.all(np.isfinite(data['t'])):
            raise InputError(f"{path}: column 't' must be finite seconds")
        stamps = np.round(data['t'] * 1e9).astype(np.int64)
        if np.any(np.diff(stamps) <= 0):
            k = int(np.argmax(np.diff(stamps) <= 0)) + 3
            raise InputError(f"{path}: line {k}: column 't' must increase strictly")
    else:
        stamps = np.arange(n, dtype=np.int64) * CSV_DEFAULT_DT_NS
    brake = data['brake'] if 'brake' in col else np.zeros(n)
    return Recording(os.path.basename(path), stamps, _f32(data['throttle']), _f32(brake), data['accel'],
                     data['speed'], lab, {'kind': 'csv', 'path': os.fspath(path)})


def load_bag(path, label=None) -> Recording:
    """Pedal/accel/odom of a bag joined by stamp with the node's StampJoin; labels from Joy.buttons[0]."""
    from hev_bag_tools import BagError, BagReader
    from hev_msgs_py import topics as T
    from hev_msgs_py.convert import from_msg
    from hev_msgs_py.node_utils import StampJoin
    wanted = (T.PEDAL, T.ACCEL, T.ODOM)
    join = StampJoin(wanted)
    cols = {k: [] for k in ('stamp', 'throttle', 'brake', 'accel', 'speed', 'label')}
    try:
        reader = BagReader(path, topics=wanted)
        reader.check_contract_types(wanted)
        for topic, msg, _log, _pub in reader.read_messages(wanted):
            r = from_msg(topic, msg)
            got = join.add(topic, r.stamp_ns, r)
            if got is None:
                continue
            p, a, o = got[T.PEDAL], got[T.ACCEL], got[T.ODOM]
            cols['stamp'].append(p.stamp_ns)
            cols['throttle'].append(p.throttle)
            cols['brake'].append(p.brake)
            cols['accel'].append(a.accel)
            cols['speed'].append(o.speed)
            cols['label'].append(label if label is not None else (p.style_truth if p.style_truth in (0, 1) else -1))
    except BagError as exc:
        raise InputError(str(exc).replace('\n', ' ')) from None
    return Recording(os.path.basename(os.path.normpath(path)), np.array(cols['stamp'], dtype=np.int64),
                     np.array(cols['throttle'], dtype=float), np.array(cols['brake'], dtype=float),
                     np.array(cols['accel'], dtype=float), np.array(cols['speed'], dtype=float),
                     np.array(cols['label'], dtype=np.int8),
                     {'kind': 'bag', 'path': os.fspath(path), 'incomplete_stamps_dropped': join.dropped})


def expand_drivers(patterns, drivers_file=None):
    """Driver names for ``patterns`` (exact names or fnmatch patterns), in the given order, patterns sorted."""
    from hev_plant_sim.drivers import driver_names
    names = driver_names(drivers_file)
    out = []
    for pat in patterns:
        hits = sorted(fnmatch.filter(names, pat)) if any(c in pat for c in '*?[') else \
            ([pat] if pat in names else [])
        if not hits:
            raise InputError(f'unknown driver {pat!r}; the drivers file has: {", ".join(names)}')
        out += [h for h in hits if h not in out]
    return out


_CACHE = {}


def _vehicle():
    if 'vehicle' not in _CACHE:
        from hev_powertrain.config import load_vehicle
        _CACHE['vehicle'] = load_vehicle()
    return _CACHE['vehicle']


def _ecms_params():
    """The ECMS controller's shipped parameters with strategy 'ecms' (a constant equivalence factor: the
    controller does not use the style level, so the data do not depend on any recogniser)."""
    if 'ecms' not in _CACHE:
        import dataclasses
        from hev_ecms_controller.config import load_params
        p = load_params()
        _CACHE['ecms'] = p if p.strategy == 'ecms' else dataclasses.replace(p, strategy='ecms')
    return _CACHE['ecms']


def closed_loop_samples(driver, cycle, vehicle=None, params=None, t_end=None):
    """Run the graph's closed loop offline and return what the style_recognizer node receives.

    Loop per step k (stamp k*dt), exactly as plant_sim <-> ecms_controller exchange it:
    ``PlantLoop.observe()`` -> the ECMS core (strategy 'ecms') decides on the pedal, speed, gear and SoC as
    received (``as_received_pedal`` / ``as_received_battery``) -> ``PlantLoop.apply(TorqueCommand)``.  The hybrid
    bus (engine 600 N·m + motor 650 N·m at the gearbox input) meets the pedal demand that the engine-only
    reference controller would saturate, so the driver's pedal / acceleration relation is the graph's.

    Sample k = the pedal of stamp k with the odom speed and acceleration of the same stamp (the acceleration of
    the state at stamp k is the one over the previous step), as the node joins pedal, accel and odom by stamp.
    Returns (stamp_ns, throttle, brake, accel, speed, style_truth) as numpy arrays, one entry per applied step.
    Deterministic: the driver's seed, integer stamps, no time dependence."""
    from hev_ecms_controller.ecms import EcmsController
    from hev_msgs_py.convert import as_received_battery, as_received_pedal
    from hev_msgs_py.data import TorqueCommand
    from hev_plant_sim.loop import PlantLoop
    vehicle = vehicle if vehicle is not None else _vehicle()
    params = params if params is not None else _ecms_params()
    loop = PlantLoop(vehicle, cycle, driver, dt=params.dt, t_end=t_end)
    ctrl = EcmsController(vehicle, params)
    n = loop.n_steps
    st, th, br, ac, sp, lb = ([0] * n, [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n, [0] * n)
    observe, apply, step = loop.observe, loop.apply, ctrl.step
    for k in range(n):
        obs = observe()
        ped = as_received_pedal(obs.pedal)
        mot = obs.motion
        r = step(ped.throttle, ped.brake, mot.speed, obs.powertrain.gear, as_received_battery(obs.battery).soc)
        apply(TorqueCommand(ped.stamp_ns, r.t_engine, r.t_motor, r.t_friction_brake_wheel, r.engine_on))
        st[k], th[k], br[k], ac[k], sp[k], lb[k] = (ped.stamp_ns, ped.throttle, ped.brake, mot.accel, mot.speed,
                                                    ped.style_truth)
    return (np.array(st, dtype=np.int64), np.array(th), np.array(br), np.array(ac), np.array(sp),
            np.array(lb, dtype=np.int8)), loop


def simulate_driver(name, drivers_file=None, cycle='ccbc') -> Recording:
    """Driver ``name`` of the drivers file over ``cycle`` in the graph's closed loop (plant + ECMS 'ecms',
    :func:`closed_loop_samples`); deterministic."""
    from hev_plant_sim.cycle import load_cycle
    from hev_plant_sim.drivers import load_driver
    driver = load_driver(name, drivers_file)
    cyc = load_cycle(cycle)
    (stamps, thr, brk, acc, spd, lab), _ = closed_loop_samples(driver, cyc)
    return Recording(name, stamps, thr, brk, acc, spd, lab,
                     {'kind': 'driver', 'seed': driver.seed, 'cycle': getattr(cyc, 'name', str(cycle)),
                      'controller': 'ecms'})


def gather(inputs, drivers, drivers_file=None, cycle='ccbc', log=None):
    """All recordings of the command line, with one progress line each on ``log``."""
    recs = []
    for spec in inputs:
        t0 = time.perf_counter()
        rec = load_source(spec)
        _say(log, f'read {spec}: {len(rec)} samples ({time.perf_counter() - t0:.1f} s)')
        recs.append(rec)
    for name in expand_drivers(drivers, drivers_file) if drivers else []:
        t0 = time.perf_counter()
        rec = simulate_driver(name, drivers_file, cycle)
        _say(log, f"simulated driver {name} (seed {rec.meta['seed']}) on {rec.meta['cycle']}: {len(rec)} samples "
                  f'({time.perf_counter() - t0:.1f} s)')
        recs.append(rec)
    return recs


def _say(log, text):
    if log is not None:
        print(text, file=log, flush=True)


# --------------------------------------------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------------------------------------------
def training_samples(recs, features, idle_speed_mps):
    """(X, y): the MOVING (speed > idle), labelled samples accepted by the tracker's validity rules, with their
    features computed by the tracker's FeatureExtractor (so training sees what the tracker sees)."""
    Xs, ys = [], []
    for rec in recs:
        fx = FeatureExtractor(features)
        push = fx.push
        rows, labs = [], []
        st, th, ac, sp, br, lb = (rec.stamp_ns.tolist(), rec.throttle.tolist(), rec.accel.tolist(),
                                  rec.speed.tolist(), rec.brake.tolist(), rec.label.tolist())
        for i in range(len(st)):
            row = push(st[i], th[i], ac[i], sp[i], br[i])
            if row is not None and lb[i] >= 0 and sp[i] > idle_speed_mps:
                rows.append(row)
                labs.append(lb[i])
        if rows:
            X = np.array(rows, dtype=float)
            ok = np.all(np.isfinite(X), axis=1)
            Xs.append(X[ok])
            ys.append(np.array(labs, dtype=np.int64)[ok])
    if not Xs:
        return np.empty((0, len(features))), np.empty(0, dtype=np.int64)
    return np.vstack(Xs), np.concatenate(ys)


def _bandwidth_arg(text):
    if text in ('silverman', 'scott'):
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'silverman', 'scott' or a positive number, got {text!r}") \
            from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f'bandwidth must be > 0, got {text!r}')
    return v


def _nonneg_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}')
    return v


def _common_args(p):
    p.add_argument('inputs', nargs='*', metavar='INPUT',
                   help='CSV file or bag (directory or .mcap), optionally PATH:aggressive / PATH:moderate')
    p.add_argument('--driver', action='append', default=[], metavar='NAME',
                   help="simulate this driver of drivers.yaml offline on the cycle (repeatable; patterns like "
                        "'train-*' allowed)")
    p.add_argument('--drivers-file', default=None, help='drivers YAML (default: config/drivers.yaml)')
    p.add_argument('--cycle', default='ccbc', help='cycle name or CSV for --driver (default: ccbc)')
    p.add_argument('-q', '--quiet', action='store_true', help='no progress lines')


def _train(argv):
    p = argparse.ArgumentParser(prog='hev-style-train', description=(
        'Fit the driving-style recogniser (KDE + Bayes + entropy weights, paper Sec. III) on labelled data and '
        'write the model JSON. Training samples: moving samples (speed above the idle threshold).'))
    _common_args(p)
    p.add_argument('-o', '--output', default=None, help='model JSON to write (default: print only)')
    p.add_argument('--features', default=','.join(DEFAULT_FEATURES),
                   help=f"comma-separated features (default {','.join(DEFAULT_FEATURES)}; the paper's: "
                        'throttle,accel)')
    p.add_argument('--bandwidth', type=_bandwidth_arg, default='silverman',
                   help="KDE bandwidth rule 'silverman' (default), 'scott' or a number")
    p.add_argument('--idle-speed', type=_nonneg_float, default=0.5,
                   help='idle threshold [m/s]: training uses samples faster than this; stored in the model '
                        '(default 0.5)')
    a = p.parse_args(argv)
    feats = check_feature_names(a.features)
    if not a.inputs and not a.driver:
        raise InputError('no training data: give CSV files / bags and/or --driver NAME')
    log = None if a.quiet else sys.stderr
    recs = gather(a.inputs, a.driver, a.drivers_file, a.cycle, log)
    X, y = training_samples(recs, feats, a.idle_speed)
    n_mod, n_agg = int(np.sum(y == 0)), int(np.sum(y == 1))
    if n_mod < 2 or n_agg < 2:
        raise InputError(f'not enough labelled moving samples: moderate={n_mod}, aggressive={n_agg} '
                         f'(each class needs >= 2)')
    model = StyleRecognizer(features=feats, bandwidth=a.bandwidth, idle_speed_mps=a.idle_speed).fit(X, y)
    print(f'trained on {len(recs)} input(s): {n_mod} moderate + {n_agg} aggressive moving samples, '
          f'features {",".join(feats)}')
    for m, cname in enumerate(('moderate', 'aggressive')):
        print(f'  weights {cname:<10s}: ' + ', '.join(f'{f}={model.weights_[m, j]:.4f}' for j, f in enumerate(feats)))
    print(format_table(model), end='')
    if a.output:
        model_io.save(model, a.output)
        print(f'wrote {a.output}')
    return 0


# --------------------------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------------------------
def track_recording(model, rec, period_s=1.0, idle_speed_mps=None):
    """Feed a recording through a StyleTracker (as the node would); returns (tracker, [StyleEstimate])."""
    tr = StyleTracker(model, period_s, idle_speed_mps)
    add = tr.add
    out = []
    st, th, ac, sp, br = (rec.stamp_ns.tolist(), rec.throttle.tolist(), rec.accel.tolist(), rec.speed.tolist(),
                          rec.brake.tolist())
    for i in range(len(st)):
        e = add(st[i], th[i], ac[i], sp[i], br[i])
        if e:
            out += e
    return tr, out


def period_truth(rec, T_ns, idle_speed_mps):
    """{period index j: truth} with truth = majority label (1 aggressive, 0 moderate) of the period's MOVING
    (speed > idle) labelled samples; a tie or no such sample gives -1 (the period is not scored)."""
    sp = rec.speed
    ok = np.isfinite(sp) & (sp > idle_speed_mps) & (rec.label >= 0)
    if not np.any(ok):
        return {}
    j = rec.stamp_ns[ok] // T_ns
    lab = rec.label[ok].astype(np.int64)
    uj, inv = np.unique(j, return_inverse=True)
    n = np.bincount(inv)
    n_agg = np.bincount(inv, weights=lab)
    truth = np.where(2 * n_agg > n, 1, np.where(2 * n_agg < n, 0, -1))
    return dict(zip(uj.tolist(), truth.tolist()))


def _metrics(levels, truth):
    levels = np.asarray(levels, dtype=np.int64)
    truth = np.asarray(truth, dtype=np.int64)
    known = truth >= 0
    confusion = {c: {lv: int(np.sum(known & (truth == c) & (levels == lv))) for lv in HIST_LEVELS}
                 for c in CLASSES}
    acc, scored = {}, {}
    for c in CLASSES:
        sel = (truth == c) & (levels != 0)
        scored[c] = int(np.sum(sel))
        ok = np.sum((levels[sel] > 0) == (c == 1))
        acc[c] = float(ok / scored[c]) if scored[c] else None
    name = {0: 'moderate', 1: 'aggressive'}
    return {
        'periods': int(levels.size),
        'accuracy': {name[c]: acc[c] for c in CLASSES},
        'scored_periods': {name[c]: scored[c] for c in CLASSES},
        'idle_periods_with_moving_truth': {name[c]: confusion[c][0] for c in CLASSES},
        'confusion': {name[c]: {str(lv): confusion[c][lv] for lv in HIST_LEVELS} for c in CLASSES},
        'histogram': {name[c]: {str(lv): (confusion[c][lv] / max(1, sum(confusion[c].values())))
                                for lv in HIST_LEVELS} for c in CLASSES},
    }


def evaluate(model, recs, period_s=1.0, idle_speed_mps=None, log=None):
    """Score per period (Eq. 26 on per-period ground truth); returns the JSON-ready result dict."""
    sources, all_lv, all_tr = [], [], []
    for rec in recs:
        t0 = time.perf_counter()
        tr, ests = track_recording(model, rec, period_s, idle_speed_mps)
        truth_of = period_truth(rec, tr.T_ns, tr.idle_speed_mps)
        lv = [e.level for e in ests]
        truth = [truth_of.get(e.stamp_ns // tr.T_ns - 1, -1) for e in ests]
        res = {'name': rec.name, 'meta': dict(rec.meta), 'samples': len(rec), 'dropped': tr.dropped_by_reason}
        res.update(_metrics(lv, truth))
        res['series'] = {'t_end_s': [e.stamp_ns / 1e9 for e in ests], 'level': lv, 'truth': truth,
                         'delta_p': [e.delta_p for e in ests]}
        sources.append(res)
        all_lv += lv
        all_tr += truth
        acc = res['accuracy']
        _say(log, f'evaluated {rec.name}: {res["periods"]} periods, moderate {_pct(acc["moderate"])}, '
                  f'aggressive {_pct(acc["aggressive"])} ({time.perf_counter() - t0:.1f} s)')
    total = _metrics(all_lv, all_tr)
    return {'period_s': float(period_s),
            'idle_speed_mps': float(model.idle_speed_mps if idle_speed_mps is None else idle_speed_mps),
            'features': list(model.features_), 'levels': list(HIST_LEVELS), 'sources': sources, 'total': total}


def _pct(x):
    return '   n/a' if x is None else f'{100 * x:5.1f}%'


def format_eval(result) -> str:
    lines = [f"Per-period accuracy (Eq. 26) at T = {result['period_s']:g} s, features "
             f"{','.join(result['features'])}; truth = majority label of the period's moving samples; "
             'idle periods (level 0) not scored',
             f"  {'source':<22s}{'periods':>8s}{'mod n':>8s}{'moderate':>10s}{'agg n':>8s}{'aggressive':>11s}"
             f"{'idle*':>7s}{'dropped':>9s}"]
    rows = [(s['name'], s) for s in result['sources']] + [('TOTAL', result['total'])]
    for name, s in rows:
        idle = sum(s['idle_periods_with_moving_truth'].values())
        drop = sum(s['dropped'].values()) if 'dropped' in s else sum(
            sum(x['dropped'].values()) for x in result['sources'])
        lines.append(f"  {name:<22s}{s['periods']:>8d}{s['scored_periods']['moderate']:>8d}"
                     f"{_pct(s['accuracy']['moderate']):>10s}{s['scored_periods']['aggressive']:>8d}"
                     f"{_pct(s['accuracy']['aggressive']):>11s}{idle:>7d}{drop:>9d}")
    lines.append('  (* idle: periods with moving ground truth whose mean speed is below the idle threshold)')
    lines.append('')
    lines.append('Confusion matrix, all sources (rows: ground truth, columns: level S; counts of periods)')
    lines.append('  ' + ' ' * 12 + ''.join(f'{lv:>7d}' for lv in HIST_LEVELS))
    for cname in ('moderate', 'aggressive'):
        lines.append(f'  {cname:<12s}' + ''.join(f"{result['total']['confusion'][cname][str(lv)]:>7d}"
                                               for lv in HIST_LEVELS))
    lines.append('Level frequency per class, all sources (%)')
    for cname in ('moderate', 'aggressive'):
        lines.append(f'  {cname:<12s}' + ''.join(f"{100 * result['total']['histogram'][cname][str(lv)]:>7.1f}"
                                               for lv in HIST_LEVELS))
    return '\n'.join(lines) + '\n'


def plot_eval(result, path):
    """PNG in the spirit of the paper's Fig. 11: level over time with the ground truth shaded (one panel per
    source), and the level frequencies per ground-truth class (all sources)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    srcs = result['sources']
    fig, axes = plt.subplots(len(srcs) + 1, 1, figsize=(10, 2.0 * len(srcs) + 3.0), squeeze=False)
    for ax, s in zip(axes[:, 0], srcs):
        t = np.asarray(s['series']['t_end_s'])
        lv = np.asarray(s['series']['level'])
        truth = np.asarray(s['series']['truth'])
        if t.size:
            ax.fill_between(t, -3.5, 3.5, where=truth == 1, step='pre', color='tab:red', alpha=0.15, lw=0,
                            label='truth aggressive')
            ax.fill_between(t, -3.5, 3.5, where=truth == 0, step='pre', color='tab:blue', alpha=0.10, lw=0,
                            label='truth moderate')
            ax.step(t, lv, where='pre', color='k', lw=0.7, label='level S')
        acc = s['accuracy']
        ax.set_title(f"{s['name']}: moderate {_pct(acc['moderate']).strip()}, aggressive "
                     f"{_pct(acc['aggressive']).strip()}", fontsize=9)
        ax.set_ylim(-3.5, 3.5)
        ax.set_yticks(HIST_LEVELS)
        ax.set_ylabel('S')
    axes[-2, 0].set_xlabel('time [s]')
    axes[0, 0].legend(loc='upper right', fontsize=7, ncol=3)
    ax = axes[-1, 0]
    x = np.arange(len(HIST_LEVELS))
    for k, (cname, color) in enumerate((('moderate', 'tab:blue'), ('aggressive', 'tab:red'))):
        h = [100 * result['total']['histogram'][cname][str(lv)] for lv in HIST_LEVELS]
        ax.bar(x + (k - 0.5) * 0.4, h, width=0.4, color=color, label=f'truth {cname}')
    ax.set_xticks(x)
    ax.set_xticklabels([str(v) for v in HIST_LEVELS])
    ax.set_xlabel('level S')
    ax.set_ylabel('frequency [%]')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _eval(argv):
    p = argparse.ArgumentParser(prog='hev-style-eval', description=(
        'Score a style model per period (Eq. 25-26) on labelled data with the same StyleTracker as the node. '
        f"Default data: the drivers {', '.join(DEFAULT_EVAL_DRIVERS)} (held out from training)."))
    _common_args(p)
    p.add_argument('--model', default=None, help='model JSON (default: config/style_model.json)')
    p.add_argument('--period', type=float, default=1.0, help='period T [s] (default 1, Eq. 25)')
    p.add_argument('--idle-speed', type=_nonneg_float, default=None,
                   help="idle threshold [m/s] (default: the model's)")
    p.add_argument('--json', default=None, help='write the results as JSON here')
    p.add_argument('--png', default=None, help='write a Fig.-11-style PNG here')
    a = p.parse_args(argv)
    model_path = a.model if a.model else os.fspath(default_model_path())
    model = model_io.load(model_path)
    drivers = a.driver if (a.driver or a.inputs) else list(DEFAULT_EVAL_DRIVERS)
    log = None if a.quiet else sys.stderr
    try:   # validate period / idle before the (long) data loading
        StyleTracker(model, a.period, a.idle_speed)
    except ValueError as exc:
        raise InputError(f'argument --period/--idle-speed: {exc}') from None
    recs = gather(a.inputs, drivers, a.drivers_file, a.cycle, log)
    result = evaluate(model, recs, a.period, a.idle_speed, log)
    result['model'] = model_path
    print(format_eval(result), end='')
    if a.json:
        with open(a.json, 'w', encoding='utf-8') as fh:
            json.dump(result, fh, indent=1, allow_nan=False)
            fh.write('\n')
        print(f'wrote {a.json}')
    if a.png:
        plot_eval(result, a.png)
        print(f'wrote {a.png}')
    return 0


# --------------------------------------------------------------------------------------------------------------
def _user_errors():
    errs = [ValueError, OSError]
    try:
        from hev_bag_tools import BagError
        errs.append(BagError)
    except ImportError:  # pragma: no cover - bag tools not installed
        pass
    return tuple(errs)


def _run(fn, prog, argv):
    try:
        return fn(argv)
    except _user_errors() as exc:
        msg = ' '.join(str(exc).split())
        print(f'{prog}: error: {msg}', file=sys.stderr)
        return 2


def train_main(argv=None) -> int:
    """``hev-style-train`` entry point; returns the exit status (0 ok, 2 user error)."""
    return _run(_train, 'hev-style-train', argv)


def eval_main(argv=None) -> int:
    """``hev-style-eval`` entry point; returns the exit status (0 ok, 2 user error)."""
    return _run(_eval, 'hev-style-eval', argv)
