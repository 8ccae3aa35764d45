"""``hev-sweep``: drivers x strategies x lambda on the offline path, the DP optimum and the hindsight-best constant
EF per driver, and the paper's Tables III-V, the gap to the optimum and the five claims, in one run folder.

Runs (``hev_experiments.offline.run_offline``, the lockstep-equivalent pure-Python path) are independent tasks on
a process pool ('spawn' context); the benchmarks depend on runs (DP: the driver's demand from its ECMS(s0) run;
hindsight: the constant-EF runs as cached bisection points; DP at equal final SoC: every strategy's final SoC).  Results are collected by key and written in a fixed order, and no task reads
anything that depends on scheduling, so the numbers do not depend on ``--jobs`` (wall-clock times are kept apart,
under ``timing`` keys).

DP benchmark (``hev_experiments.dp``)
-------------------------------------
* demand: the driver's ECMS(s0) run, ``source='delivered'`` (config/sweep.yaml ``dp.demand_source``): the
  torque the plant delivered, i.e. the trajectory the bus actually drove.  Not the pedal demand: below the engine's
  idle speed the ECMS controllers launch on the motor alone (at most its 650 N·m), while the pedal map (Eq. 5)
  asks for the hybrid's combined full-load torque, so at hard launches (aggressive drivers) every strategy
  delivers less than the pedal demand and drives the trajectory of the delivered torque; a DP on the pedal demand
  would have to drive a faster bus than any strategy did and burn more fuel than the ECMS (measured with the
  driver models before commit 7ef1d61: 60 s of aggressive-1, 385 steps short by up to 420 N·m, DP 58.6 g vs ECMS
  43.7 g).  The shortfall is reported
  (``pedal_shortfall_*`` in the demand run's metrics), and every run's ``traj_max_speed_dev_mps`` (max |v - v_ref|
  against the demand run) shows that all strategies drove the same trajectory.
* boundary line (``dp.DPOptions.boundary_line``, config ``dp.boundary_line``): the exact lowest viable SoC is
  tracked per step; without it the infeasible region creeps up a grid cell per forced-discharge step and the DP
  is far from optimal for drivers who floor the pedal (see dp.solve_controls).
* every DP solve uses a LINEAR terminal value lambda (soc0 - SoC_K) on the same precomputed controls; by
  Everett's theorem the result is the exact fuel optimum F(s) among all control sequences that end at the SoC s
  it reaches, and F'(s) = lambda.  The solves are points (s_i, F_i, lambda_i) of the convex frontier F.
* DP min-xi: lambda = Eq. 33's own charge value Q_max U_oc / (Q_diesel eta_e eta_m): the control that minimises
  xi itself, a lower bound of every strategy's xi on this trajectory -> gap (a*).
* highest reachable final SoC: a solve at a very large co-state (``dp.lambda_max_ef``).  If it is below SoC0, no
  control sequence sustains the charge on this demand, and the "DP at SoC0" does not exist.
* (a) DP at SoC_f = SoC0 (where reachable) and (b) the DP at EQUAL final SoC for every strategy: F at those SoCs.
  More solves (co-state aimed by interpolating lambda(s) on the frontier) until every target lies between two
  frontier points at most ``dp.frontier_max_gap`` apart; F there = cubic Hermite from (F_i, lambda_i) of the two,
  bracketed by the tangents (lower bound) and the chord (upper bound), both reported.  This gives what
  ``dp.solve_dp(soc_final=s)`` gives for each target (its shooting converges to such a point) at 1-2 solves per
  driver instead of 3-12 per target (measured: shooting per target took 610 s CPU for 40 targets, over budget).
  Why (b): Eq. 33 credits charge at 1 / (Q eta_e eta_m) with eta_e eta_m = 0.36 (config/evaluation.yaml), i.e. at
  an EF of 2.78, not at the optimum's marginal value of charge (the co-state as an EF, reported), so on xi alone a
  strategy that over-charges can look better than the optimum.
* regeneration up to delta = 1.2 (config/sweep.yaml ``dp.delta``, the DP's default): the Eq. 31 overload that
  AECMS-style may use while the driver is aggressive, with the rated rule (delta = 1) and less among the DP's
  choices, so that every strategy is inside the DP's choice set and the gap to the DP is a gap to a bound.  (The
  DP, without a thermal model, may use the overload at every stop: a bound, not a drivable policy.)
"""
from __future__ import annotations

import argparse
import csv
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hev_powertrain.errors import ConfigError

SOC_REF = 0.6            # SoC_ref (paper Sec. IV-V); the evaluation constant is config/evaluation.yaml's
SERIES_EVERY = 25        # steps between samples of the series kept for figures (0.5 s at 50 Hz)
STRATEGY_TOKENS = ('ecms_fixed', 'ecms', 'aecms_soc', 'aecms_style', 'aecms_style_soc')
EQUAL_SOC_MODES = ('all', 'best', 'none')


class SweepConfigError(ConfigError):
    """A mistake in config/sweep.yaml or on the command line: "<file>: key '<key>': got <v>, expected <what>"."""


# ================================================================================================== configuration
@dataclass(frozen=True)
class SweepConfig:
    cycle: str = 'ccbc'
    drivers: tuple = ('moderate-1', 'moderate-2', 'moderate-3', 'aggressive-1', 'aggressive-2')
    strategies: tuple = STRATEGY_TOKENS
    ecms_fixed_s: float = 2.5
    lambdas: tuple = (0.05, 0.10, 0.15)
    style_soc_lambda: float = 0.15
    soc0: float = 0.6
    dp_enabled: bool = True
    dp_delta: float = 1.2
    strategy_s0: float = 0.0     # s0 of the ecms / aecms_* variants (<= 0: derived from the maps)
    dp_boundary_line: bool = True
    dp_demand_source: str = 'delivered'
    equal_soc: str = 'all'
    dp_frontier_max_gap: float = 0.05
    dp_frontier_max_bracket: float = 0.01
    dp_max_solves: int = 6
    dp_lambda_max_ef: float = 50.0
    hindsight_enabled: bool = True
    hs_s_lo: float = 2.0
    hs_s_hi: float = 3.2
    hs_soc_target: float = 0.6
    hs_tol: float = 2e-3
    hs_max_runs: int = 7
    t_end: float = -1.0
    vehicle: str = ''          # vehicle YAML; '' = config/vehicles/city_bus_18t.yaml
    source: str = '<defaults>'


def _num(file, key, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
        raise SweepConfigError(file, key, v, f'a number in [{lo}, {hi}]')
    return float(v)


_SWEEP_KEYS = {'cycle', 'drivers', 'strategies', 'ecms_fixed_s', 'lambdas', 'style_soc_lambda', 'soc0', 'dp',
               'hindsight', 'vehicle', 's0'}
_DP_KEYS = {'enabled', 'delta', 'boundary_line', 'demand_source', 'equal_soc', 'frontier_max_gap',
            'frontier_max_bracket', 'max_solves', 'lambda_max_ef'}
_HS_KEYS = {'enabled', 's_lo', 's_hi', 'soc_target', 'tol', 'max_runs'}


def load_sweep_config(path=None) -> SweepConfig:
    from hev_powertrain.config import load_yaml
    from hev_powertrain.paths import config_path
    path = Path(path) if path else Path(config_path('sweep.yaml'))
    doc = load_yaml(path, SweepConfigError, "a mapping with the key 'sweep'")    # safe loading only
    for k in doc:
        if k != 'sweep':
            raise SweepConfigError(path, str(k), doc[k], "only the top-level key 'sweep'")
    if not isinstance(doc.get('sweep'), dict):
        raise SweepConfigError(path, 'sweep', doc.get('sweep', '<missing>'), 'a mapping')
    d = doc['sweep']
    dp = d.get('dp', {}) or {}
    hs = d.get('hindsight', {}) or {}
    for name, m in (('sweep.dp', dp), ('sweep.hindsight', hs)):
        if not isinstance(m, dict):
            raise SweepConfigError(path, name, m, 'a mapping')
    # a misspelt key (lamdas) would otherwise silently leave the default in force
    for where, m, allowed in (('sweep', d, _SWEEP_KEYS), ('sweep.dp', dp, _DP_KEYS), ('sweep.hindsight', hs, _HS_KEYS)):
        for k in m:
            if k not in allowed:
                raise SweepConfigError(path, f'{where}.{k}', m[k], 'one of the keys ' + ', '.join(sorted(allowed)))
    for key, m in (('sweep.dp.enabled', dp), ('sweep.hindsight.enabled', hs)):
        if 'enabled' in m and not isinstance(m['enabled'], bool):
            raise SweepConfigError(path, key, m['enabled'], 'true or false')
    if 'cycle' in d and (not isinstance(d['cycle'], str) or not d['cycle']):
        raise SweepConfigError(path, 'sweep.cycle', d['cycle'], 'a shipped cycle name or a CSV path')
    for key in ('drivers', 'strategies'):
        if isinstance(d.get(key), list) and not all(isinstance(x, str) for x in d[key]):
            raise SweepConfigError(path, f'sweep.{key}', d[key], 'a list of names')
    c = SweepConfig()
    kw = {'source': str(path)}
    if 'cycle' in d:
        kw['cycle'] = str(d['cycle'])
    if 'vehicle' in d:
        if not isinstance(d['vehicle'], str):
            raise SweepConfigError(path, 'sweep.vehicle', d['vehicle'], "a vehicle YAML path ('' = the default)")
        kw['vehicle'] = _vehicle_path(d['vehicle'], path.parent)
    for key in ('drivers', 'strategies', 'lambdas'):
        if key in d:
            if not isinstance(d[key], list) or not d[key]:
                raise SweepConfigError(path, f'sweep.{key}', d[key], 'a non-empty list')
    if 'drivers' in d:
        kw['drivers'] = tuple(str(x) for x in d['drivers'])
    if 'strategies' in d:
        kw['strategies'] = tuple(str(x) for x in d['strategies'])
    if 'lambdas' in d:
        kw['lambdas'] = tuple(_num(path, 'sweep.lambdas', x, 0.0, 2.0) for x in d['lambdas'])
    for key, lo, hi in (('ecms_fixed_s', 0.5, 6.0), ('style_soc_lambda', 0.0, 2.0), ('soc0', 0.3, 0.9)):
        if key in d:
            kw[key] = _num(path, f'sweep.{key}', d[key], lo, hi)
    if 's0' in d:
        kw['strategy_s0'] = _num(path, 'sweep.s0', d['s0'], 0.0, 6.0)
    if 'enabled' in dp:
        kw['dp_enabled'] = bool(dp['enabled'])
    if 'boundary_line' in dp:
        if not isinstance(dp['boundary_line'], bool):
            raise SweepConfigError(path, 'sweep.dp.boundary_line', dp['boundary_line'], 'true or false')
        kw['dp_boundary_line'] = dp['boundary_line']
    if 'delta' in dp:
        kw['dp_delta'] = _num(path, 'sweep.dp.delta', dp['delta'], 0.1, 3.0)
    if 'demand_source' in dp:
        if dp['demand_source'] not in ('pedal', 'delivered'):
            raise SweepConfigError(path, 'sweep.dp.demand_source', dp['demand_source'], 'pedal or delivered')
        kw['dp_demand_source'] = dp['demand_source']
    if 'equal_soc' in dp:
        if dp['equal_soc'] not in EQUAL_SOC_MODES:
            raise SweepConfigError(path, 'sweep.dp.equal_soc', dp['equal_soc'], 'one of ' + ', '.join(EQUAL_SOC_MODES))
        kw['equal_soc'] = dp['equal_soc']
    if 'frontier_max_gap' in dp:
        kw['dp_frontier_max_gap'] = _num(path, 'sweep.dp.frontier_max_gap', dp['frontier_max_gap'], 1e-3, 0.2)
    if 'frontier_max_bracket' in dp:
        kw['dp_frontier_max_bracket'] = _num(path, 'sweep.dp.frontier_max_bracket', dp['frontier_max_bracket'],
                                             1e-4, 0.2)
    if 'lambda_max_ef' in dp:
        kw['dp_lambda_max_ef'] = _num(path, 'sweep.dp.lambda_max_ef', dp['lambda_max_ef'], 5.0, 1e4)
    if 'max_solves' in dp:
        v = dp['max_solves']
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 50:
            raise SweepConfigError(path, 'sweep.dp.max_solves', v, 'an integer in [0, 50]')
        kw['dp_max_solves'] = v
    if 'enabled' in hs:
        kw['hindsight_enabled'] = bool(hs['enabled'])
    for key, attr, lo, hi in (('s_lo', 'hs_s_lo', 0.5, 6.0), ('s_hi', 'hs_s_hi', 0.5, 6.0),
                              ('soc_target', 'hs_soc_target', 0.3, 0.9), ('tol', 'hs_tol', 1e-5, 0.05)):
        if key in hs:
            kw[attr] = _num(path, f'sweep.hindsight.{key}', hs[key], lo, hi)
    if 'max_runs' in hs:
        v = hs['max_runs']
        if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= 40:
            raise SweepConfigError(path, 'sweep.hindsight.max_runs', v, 'an integer in [2, 40]')
        kw['hs_max_runs'] = v
    c = replace(c, **kw)
    validate_config(c, path)
    return c


def plugin_tokens() -> tuple:
    """Strategy tokens beyond STRATEGY_TOKENS: every other registered strategy (plug-ins, hev_ecms_controller.registry)
    is a token of its own name."""
    from hev_ecms_controller.registry import available_strategies
    return tuple(n for n in available_strategies() if n not in STRATEGY_TOKENS)


def _vehicle_path(v: str, base: Path) -> str:
    """An absolute vehicle path (relative to ``base``; a bare name = config/vehicles/<name>.yaml): the sweep switches
    to a configuration snapshot, so a relative path must not change meaning."""
    if not v:
        return ''
    if '/' not in v and not v.endswith('.yaml'):
        from hev_powertrain.paths import config_path
        return str(config_path(f'vehicles/{v}.yaml'))
    p = Path(v)
    return str((p if p.is_absolute() else base / p).resolve())


def validate_config(c: SweepConfig, where='command line'):
    bad = [s for s in c.strategies if s not in STRATEGY_TOKENS + plugin_tokens()]
    if bad:
        raise SweepConfigError(where, 'strategies', bad, 'tokens from ' + ', '.join(STRATEGY_TOKENS + plugin_tokens()))
    from hev_ecms_controller.registry import check_strategy
    for tok in c.strategies:                   # a registered plug-in that cannot be loaded: say so now
        problem = check_strategy(tok) if tok in plugin_tokens() else None
        if problem:
            raise SweepConfigError(where, 'strategies', tok, problem)
    if not c.drivers:
        raise SweepConfigError(where, 'drivers', list(c.drivers), 'at least one driver')
    if len(set(c.drivers)) != len(c.drivers):
        raise SweepConfigError(where, 'drivers', list(c.drivers), 'each driver once')
    if not (c.hs_s_lo < c.hs_s_hi):
        raise SweepConfigError(where, 'hindsight.s_lo/s_hi', (c.hs_s_lo, c.hs_s_hi), 's_lo < s_hi')


# ================================================================================================== variants
@dataclass(frozen=True)
class Variant:
    key: str              # stable name used in tables and metrics.json
    strategy: str         # hev_ecms_controller strategy
    s0: float             # <= 0: derived from the maps
    lambda_style: float
    title: str

    def spec(self, driver, cfg: SweepConfig):
        from .offline import RunSpec
        return RunSpec(driver=driver, strategy=self.strategy, lambda_style=self.lambda_style, s0=self.s0,
                       cycle=cfg.cycle, t_end=cfg.t_end, soc0=cfg.soc0, vehicle_config=cfg.vehicle)


def lam_key(lam):
    return f'{lam:g}'


def build_variants(cfg: SweepConfig) -> list[Variant]:
    """The strategy variants of a sweep, in the fixed order of STRATEGY_TOKENS then lambda.  ``cfg.strategy_s0``
    (config ``sweep.s0``; 2.6 = the paper's Tables IV-V) is the s0 of every variant but ecms_fixed (<= 0: derived)."""
    out = []
    s0 = cfg.strategy_s0 if cfg.strategy_s0 > 0 else 0.0
    for tok in STRATEGY_TOKENS:
        if tok not in cfg.strategies:
            continue
        if tok == 'ecms_fixed':
            s = cfg.ecms_fixed_s
            out.append(Variant(f'ecms_s{s:g}', 'ecms', s, 0.0, f'ECMS (s = {s:g})'))
        elif tok == 'ecms':
            out.append(Variant('ecms_s0', 'ecms', s0, 0.0, f'ECMS (s0{f" = {s0:g}" if s0 > 0 else ""})'))
        elif tok == 'aecms_soc':
            out.append(Variant('aecms_soc', 'aecms_soc', s0, 0.0, 'AECMS-SoC (Eq. 29)'))
        elif tok == 'aecms_style':
            for lam in sorted(set(cfg.lambdas)):
                out.append(Variant(f'aecms_style_l{lam_key(lam)}', 'aecms_style', s0, lam,
                                   f'AECMS-style λ={lam:g}'))
        else:
            lam = cfg.style_soc_lambda
            out.append(Variant(f'aecms_style_soc_l{lam_key(lam)}', 'aecms_style_soc', s0, lam,
                               f'AECMS-style+SoC λ={lam:g}'))
    from hev_ecms_controller.registry import uses_style
    for tok in (t for t in cfg.strategies if t not in STRATEGY_TOKENS):      # plug-ins, in the order given
        if uses_style(tok):                    # a style-using plug-in: at every lambda, like aecms_style
            out += [Variant(f'{tok}_l{lam_key(lam)}', tok, s0, lam, f'{tok} λ={lam:g}')
                    for lam in sorted(set(cfg.lambdas))]
        else:
            out.append(Variant(tok, tok, s0, 0.0, tok))
    return out


def driver_group(name: str, truth_share=None) -> str:
    """'moderate' / 'aggressive': the paper's labelling of its drivers (names moderate-* / aggressive-*), else the
    measured ground-truth aggressive share (>= 0.5: aggressive)."""
    if name.startswith('moderate'):
        return 'moderate'
    if name.startswith('aggressive'):
        return 'aggressive'
    return 'aggressive' if truth_share is not None and truth_share >= 0.5 else 'moderate'


# ================================================================================================== worker side
_RES: dict = {}


def _resources(vehicle_config='', cycle='ccbc'):
    """Vehicle, cycle, recogniser model and evaluation constants, loaded once per process (and config tree)."""
    key = (vehicle_config, cycle, os.environ.get('HEV_CONFIG_DIR', ''))
    if key not in _RES:
        from hev_plant_sim.cycle import load_cycle
        from hev_powertrain.config import load_vehicle
        from hev_style_recognizer import model_io
        from hev_style_recognizer.defaults import default_model_path

        from .metrics import EvaluationConstants
        from .run import nominal_voltage
        veh = load_vehicle(vehicle_config or None)
        _RES[key] = dict(vehicle=veh, cycle=load_cycle(cycle), model=model_io.load(default_model_path()),
                         constants=EvaluationConstants.load(), u_nom=nominal_voltage(veh))
    return _RES[key]


def ef_per_co_state(vehicle, soc):
    """g of fuel per unit SoC per unit EF: lambda [g/SoC] = EF * Q_max U_oc(SoC) / Q_LHV (the EF of Eq. 27 as a
    co-state on the SoC, as benchmarks/bench_dp.py reports it)."""
    return vehicle.battery.q_max_c * float(vehicle.battery.ocv(soc)) / vehicle.engine.fuel_lhv_j_per_g


def _xi(res, fuel_g, soc_final, distance_m):
    from .metrics import equivalent_fuel_l_per_100km, soc_energy_j
    c = res['constants']
    e = soc_energy_j(soc_final, c.soc_ref, res['vehicle'].battery.capacity_ah, res['u_nom'])
    return equivalent_fuel_l_per_100km(fuel_g, e, distance_m, c)


def _one_run(spec, res):
    from .metrics import compute_metrics
    from .offline import run_offline
    r = run_offline(spec, vehicle=res['vehicle'], model=res['model'], cycle=res['cycle'])
    tr = r.trace
    m = compute_metrics(tr, res['vehicle'].battery.capacity_ah, res['u_nom'], res['constants'])
    ef = np.asarray(tr['ef'], float)
    m.update(s0_used=float(r.s0), ef_mean=float(ef.mean()), ef_min=float(ef.min()), ef_max=float(ef.max()),
             clip_counts=dict(sorted(r.summary.get('clip_counts', {}).items())),
             input_rejections=int(r.summary.get('input_rejections', 0)),
             min_gap_m=float(r.summary.get('min_gap_m', math.nan)),
             )
    return r, m


def task_run(spec_kw: dict, want: tuple = ()) -> dict:
    """One offline run -> {'metrics', 'timing', + 'demand' / 'series' / 'trace' if wanted}."""
    from .dp import demand_from_trace
    from .offline import RunSpec
    w0, c0 = time.perf_counter(), time.process_time()
    spec = RunSpec(**spec_kw)
    res = _resources(spec.vehicle_config, spec.cycle)
    r, m = _one_run(spec, res)
    out = {'metrics': m}
    tr = r.trace
    if want and want[0].startswith('demand'):
        src = want[0].split(':')[1]
        out['demand'] = demand_from_trace(res['vehicle'], tr, src)
        if src != 'pedal':          # how far the delivered torque fell short of the pedal demand (Eq. 5)
            ped = demand_from_trace(res['vehicle'], tr, 'pedal')
            short = ped.t_traction - out['demand'].t_traction
            m['pedal_shortfall_steps'] = int(np.count_nonzero(short > 1e-6))
            m['pedal_shortfall_max_nm'] = float(short.max())
            m['pedal_shortfall_energy_share'] = float(
                np.sum(np.maximum(short, 0.0) * ped.n_in) / max(np.sum(ped.t_traction * ped.n_in), 1e-9))
    out['speed'] = np.asarray(tr['speed'], dtype=float)      # for the same-trajectory check (not saved)
    if 'series' in want:
        out['series'] = {k: np.asarray(tr[k])[::SERIES_EVERY].copy() for k in ('t', 'soc', 'fuel_g', 'ef')}
    if 'trace' in want:
        out['trace'] = tr
    out['timing'] = {'wall_s': time.perf_counter() - w0, 'cpu_s': time.process_time() - c0,
                     'run_wall_s': r.wall_s}
    return out


def _dp_options(cfg_kw: dict):
    from .dp import DPOptions
    return DPOptions(**cfg_kw)


def lambda_eq33(res) -> float:
    """Eq. 33's own value of charge [g per unit SoC]: Q_max U_oc / (Q_diesel eta_e eta_m).  With this terminal slope
    the DP minimises fuel - (SoC_f - SoC_ref) * lambda = the numerator of xi: the xi-optimal control."""
    c = res['constants']
    return res['vehicle'].battery.capacity_ah * 3600.0 * res['u_nom'] / (
        c.diesel_lhv_j_per_kg / 1000.0 * c.eta_engine * c.eta_motor)


def _grid_info(r, demand):
    o, grid = r.options, r.soc_grid
    return {'soc_lo': float(grid[0]), 'soc_hi': float(grid[-1]), 'n_soc': int(len(grid)),
            'h': float(grid[1] - grid[0]), 'n_controls': int(r.n_controls), 'dt_s': float(r.dt),
            'steps': int(len(demand)), 'n_te': o.n_te, 'n_regen': o.n_regen, 'delta': o.delta}


def _solve_point(ctrl, battery, soc0, opts, lam):
    from .dp import solve_controls
    r = solve_controls(ctrl, battery, soc0, opts, terminal_slope=float(lam))
    return (float(r.soc_final), float(r.fuel_g), float(lam)), r


def task_dp(demand, soc0, opts_kw: dict, lam_max_ef: float, vehicle_config='', cycle='ccbc') -> dict:
    """The DP frontier's first points: the xi-optimal solve (terminal slope = Eq. 33's, ``lambda_eq33``) and, if it
    ends below soc0, a solve at a very high co-state (lam_max_ef as an EF) that gives the highest final SoC the
    demand allows (soc0 is unreachable if that is below it).  Each solve is, by Everett's theorem, the fuel
    optimum F(s) among all control sequences that end at the SoC s it reaches, with F'(s) = its lambda."""
    from .dp import build_controls
    w0, c0 = time.perf_counter(), time.process_time()
    res = _resources(vehicle_config, cycle)
    veh = res['vehicle']
    conv = ef_per_co_state(veh, soc0)
    opts = _dp_options(opts_kw)
    ctrl = build_controls(veh, demand, opts)
    lam33 = lambda_eq33(res)
    p33, r = _solve_point(ctrl, veh.battery, soc0, opts, lam33)
    front = [p33]
    soc_max = None
    if p33[0] < soc0:
        pm, _ = _solve_point(ctrl, veh.battery, soc0, opts, lam_max_ef * conv)
        front.append(pm)
        soc_max = pm[0]
    out = {
        'xi_opt': {'fuel_g': r.fuel_g, 'soc_final': r.soc_final,
                   'xi_l_per_100km': _xi(res, r.fuel_g, r.soc_final, demand.distance_m),
                   'lambda_g_per_soc': lam33, 'lambda_as_ef': lam33 / conv, 'engine_starts': int(r.engine_starts),
                   'infeasible_steps': int(r.infeasible_steps), 'n_charge_clipped': int(r.n_charge_clipped),
                   'n_shortfall': int(np.count_nonzero(ctrl.shortfall)) if ctrl.shortfall is not None else 0},
        'frontier': front, 'soc_max': soc_max, 'lambda_max_ef': lam_max_ef if soc_max is not None else None,
        'distance_km': demand.distance_m / 1000.0, 'grid': _grid_info(r, demand), 'n_solves': len(front),
        'soc0': float(soc0), 'ef_per_co_state': conv,
        'series': {'t': (np.arange(1, len(demand) + 1) * demand.dt)[::SERIES_EVERY],
                   'soc': r.soc[1:][::SERIES_EVERY].copy(), 'fuel_g': np.cumsum(r.fuel_step_g)[::SERIES_EVERY]},
    }
    out['timing'] = {'wall_s': time.perf_counter() - w0, 'cpu_s': time.process_time() - c0,
                     'last_solve_s': {k: float(v) for k, v in r.runtime_s.items()}}
    return out


def frontier_value(front, s):
    """F(s) on the DP frontier [(s_i, F_i, lambda_i)] (F convex, F' = lambda): cubic Hermite between the two
    points that bracket s, clipped to [max of the two tangents (a lower bound), chord (an upper bound)];
    outside the points: the nearest end's tangent (a lower bound, flagged).  Returns a dict."""
    pts = sorted({p[0]: p for p in front}.values())
    s = float(s)
    for p in pts:
        if abs(p[0] - s) <= 1e-9:
            return {'fuel_dp_g': p[1], 'lower_g': p[1], 'upper_g': p[1], 'lambda_g_per_soc': p[2],
                    'bracket': [p[0], p[0]], 'status': 'on a frontier point'}
    if s < pts[0][0] or s > pts[-1][0]:
        e = pts[0] if s < pts[0][0] else pts[-1]
        f = max(0.0, e[1] + e[2] * (s - e[0]))
        return {'fuel_dp_g': f, 'lower_g': f, 'upper_g': math.nan, 'lambda_g_per_soc': e[2],
                'bracket': [e[0], e[0]], 'status': 'extrapolated (tangent: lower bound)'}
    i = max(j for j in range(len(pts) - 1) if pts[j][0] < s)
    a, b = pts[i], pts[i + 1]
    h = b[0] - a[0]
    t = (s - a[0]) / h
    herm = ((2 * t ** 3 - 3 * t ** 2 + 1) * a[1] + (t ** 3 - 2 * t ** 2 + t) * h * a[2]
            + (-2 * t ** 3 + 3 * t ** 2) * b[1] + (t ** 3 - t ** 2) * h * b[2])
    lower = max(a[1] + a[2] * (s - a[0]), b[1] + b[2] * (s - b[0]), 0.0)
    upper = a[1] + (b[1] - a[1]) * t
    status = 'interpolated'
    if lower > upper:                 # DP discretisation noise against convexity: take the chord
        herm, status = upper, 'interpolated (non-convex data: chord)'
    elif not (lower <= herm <= upper):   # the cubic leaves the bracket (very unequal slopes): its midpoint
        herm, status = 0.5 * (lower + upper), 'interpolated (bracket midpoint)'
    # the co-state there: linear between the two solves' -- meaningful only if they are alike (near the highest
    # reachable SoC it climbs steeply: then only a lower bound, flagged)
    return {'fuel_dp_g': min(max(herm, lower), upper), 'lower_g': lower, 'upper_g': upper,
            'lambda_g_per_soc': a[2] + (b[2] - a[2]) * t, 'lambda_resolved': bool(b[2] <= 1.5 * a[2]),
            'bracket': [a[0], b[0]], 'status': status}


def _covered(pts, s, max_gap, max_bracket=math.inf):
    """s lies between two frontier points at most max_gap apart, and F(s) is bracketed within max_bracket
    (relative: (upper - lower) / F; near the highest reachable SoC the co-state climbs steeply and two close
    points can still bracket F loosely)."""
    xs = [p[0] for p in pts]
    if any(abs(x - s) <= 1e-9 for x in xs):
        return True
    lo = [x for x in xs if x < s]
    hi = [x for x in xs if x > s]
    if not (lo and hi and min(hi) - max(lo) <= max_gap):
        return False
    if math.isfinite(max_bracket):
        v = frontier_value(pts, s)
        if v['upper_g'] - v['lower_g'] > max_bracket * max(v['fuel_dp_g'], 1.0):
            return False
    return True


def _aim_lambda(pts, aim, k_ef, conv, lam_lo, lam_hi):
    """Co-state expected to end at SoC ``aim``, safeguarded: between the frontier points just below and just above
    ``aim`` linear in (s, lambda), with the LARGEST lambda known to end at the lower point's SoC and the SMALLEST
    known to end at the upper one's (several co-states can end at the same SoC where a constraint binds), so a
    solve that lands on an old SoC still narrows the co-state bracket; outside the points: the ECMS sensitivity
    k_ef (final SoC per unit EF) from the nearest end; clamped to [lam_lo, lam_hi]."""
    below = [p for p in pts if p[0] < aim - 1e-9]
    above = [p for p in pts if p[0] > aim + 1e-9]
    if below and above:
        sa = max(p[0] for p in below)
        sb = min(p[0] for p in above)
        la = max(p[2] for p in below if p[0] == sa)
        lb = min(p[2] for p in above if p[0] == sb)
        f = (aim - sa) / (sb - sa)
        # near the highest reachable SoC the co-state climbs steeply: interpolate its logarithm there
        lam = la * (lb / la) ** f if la > 0 and lb > 2.0 * la else la + (lb - la) * f
    elif above:
        sb = min(p[0] for p in above)
        lam = min(p[2] for p in above if p[0] == sb) - (sb - aim) / k_ef * conv
    else:
        sa = max(p[0] for p in below)
        lam = max(p[2] for p in below if p[0] == sa) + (aim - sa) / k_ef * conv
    return min(max(lam, lam_lo), lam_hi)


def task_dp_equal(demand, soc0, opts_kw: dict, frontier: list, targets: list, k_ef: float, max_gap: float,
                  max_solves: int, soc_max=None, lam_max_ef=50.0, vehicle_config='', cycle='ccbc',
                  max_bracket=0.01, soc0_solves=2) -> dict:
    """(b) DP fuel at each target final SoC ([(name, soc)], plus soc0 itself when reachable): more frontier solves
    until every target lies between two points at most ``max_gap`` apart with F bracketed within ``max_bracket``
    (at most ``max_solves``; then at most ``soc0_solves`` for soc0), then ``frontier_value``.  The same as
    ``dp.solve_dp(soc_final=s)`` for every target (Everett), without a shooting per target."""
    from .dp import build_controls
    w0, c0 = time.perf_counter(), time.process_time()
    res = _resources(vehicle_config, cycle)
    veh = res['vehicle']
    conv = ef_per_co_state(veh, soc0)
    opts = _dp_options(opts_kw)
    front = [tuple(map(float, p)) for p in frontier]
    reach = soc_max if soc_max is not None else math.inf
    want = [(n, float(s)) for n, s in targets]
    if soc0 <= reach + 1e-9:
        want.append(('__soc0__', float(soc0)))
    ctrl = None
    solves = 0
    lam_hi = lam_max_ef * conv

    def solve(lam):
        nonlocal ctrl, solves
        if ctrl is None:
            ctrl = build_controls(veh, demand, opts)
        p, _ = _solve_point(ctrl, veh.battery, soc0, opts, lam)
        solves += 1
        front.append(p)

    # phase 1: the strategies' final SoCs (gap (b)), from the lowest up, at most max_solves
    n1 = 0
    while n1 < max_solves:
        todo = sorted({s for n, s in want if n != '__soc0__' and s <= reach
                       and not _covered(front, s, max_gap, max_bracket)})
        if not todo:
            break
        s = todo[0]
        xs = [p[0] for p in front]
        below = max((x for x in xs if x < s), default=None)
        above = min((x for x in xs if x > s), default=None)
        if below is None or s - below > 0.9 * max_gap:
            aim = s - 0.3 * max_gap                           # a lower anchor near the uncovered target
        elif above is not None and above - below <= max_gap:   # close points, loose F bracket: split at s
            aim = s
        else:                                                 # greedy interval cover: as high as still covers s
            aim = max(s + 0.02 * max_gap, below + 0.9 * max_gap)
            if above is not None:
                aim = min(aim, 0.5 * (s + above) if above - below > max_gap else aim)
        if math.isfinite(reach):
            aim = min(aim, 0.5 * (s + reach))
        lam = _aim_lambda(front, aim, k_ef, conv, 0.3 * conv, lam_hi)
        if any(abs(lam - q[2]) <= 1e-9 * max(1.0, lam) for q in front):
            break                                             # that co-state was solved already: no progress
        solve(lam)
        n1 += 1
    # phase 2: SoC0 itself (gap (a)), at most soc0_solves more: next to the highest reachable SoC the final SoC
    # saturates in the co-state (measured on moderate-3: EF 2.78 -> 0.5867, 5.7 -> 0.6022, 50 -> 0.6040), so
    # bisect the co-state's logarithm there
    n2 = 0
    while n2 < soc0_solves and soc0 <= reach and not _covered(front, soc0, max_gap, max_bracket):
        below = [p for p in front if p[0] < soc0]
        above = [p for p in front if p[0] > soc0]
        if below and above:
            sa, sb = max(q[0] for q in below), min(q[0] for q in above)
            la = max(p[2] for p in below if p[0] == sa)
            lb = min(p[2] for p in above if p[0] == sb)
            lam = math.sqrt(la * lb) if lb > 2.0 * la else _aim_lambda(front, soc0, k_ef, conv, 0.3 * conv, lam_hi)
        else:
            lam = _aim_lambda(front, soc0, k_ef, conv, 0.3 * conv, lam_hi)
        if any(abs(lam - q[2]) <= 1e-9 * max(1.0, lam) for q in front):
            break
        solve(lam)
        n2 += 1
    out = {}
    for name, s in want:
        v = frontier_value(front, s) if s <= reach + 1e-9 else {
            'fuel_dp_g': math.nan, 'status': f'unreachable (highest DP final SoC {reach:.4f})'}
        lam_ok = v.get('lambda_resolved', True)
        v.update(soc_target=s, lambda_as_ef=v.get('lambda_g_per_soc', math.nan) / conv if lam_ok else math.nan,
                 covered=bool(_covered(front, s, max_gap, max_bracket)),
                 xi_l_per_100km=_xi(res, v['fuel_dp_g'], s, demand.distance_m) if math.isfinite(v['fuel_dp_g'])
                 else math.nan)
        out[name] = v
    return {'targets': out, 'frontier': sorted(front), 'n_solves': solves,
            'timing': {'wall_s': time.perf_counter() - w0, 'cpu_s': time.process_time() - c0}}


def task_hindsight(driver: str, base_kw: dict, known: list, s_lo: float, s_hi: float, target: float, tol: float,
                   max_runs: int, soc_max=None) -> dict:
    """Hindsight-best constant EF: bracket the target final SoC from the known constant-EF runs (cached, free),
    then ``dp.hindsight_ef`` bisection; at most max_runs fresh offline runs.  If the DP's highest reachable final
    SoC ``soc_max`` is below the target, no constant EF can reach it: no run, status 'unreachable'."""
    from .dp import hindsight_ef
    from .offline import RunSpec
    w0, c0 = time.perf_counter(), time.process_time()
    res = _resources(base_kw.get('vehicle_config', ''), base_kw.get('cycle', 'ccbc'))
    cache = {float(s): m for s, m in known}
    fresh = []

    class Budget(Exception):
        pass

    def run(s):
        s = float(s)
        if s not in cache:
            if len(fresh) >= max_runs:
                raise Budget()
            _, m = _one_run(RunSpec(**dict(base_kw, driver=driver, strategy='ecms', s0=s)), res)
            cache[s] = m
            fresh.append(s)
        return cache[s]['soc_final'], cache[s]

    def bracket():
        """Points around the target: one extrapolation with the slope of the known points, then the range's end
        (the final SoC saturates in s: repeated extrapolation creeps towards the end in small steps)."""
        for attempt in range(max_runs + 2):
            pts = sorted((s, m['soc_final']) for s, m in cache.items())
            below = [p for p in pts if p[1] < target]
            above = [p for p in pts if p[1] > target]
            if below and above:
                lo = below[-1]                                        # largest s ending below the target
                hi = next((p for p in above if p[0] > lo[0]), None)   # smallest s above it ending above
                if hi is not None:
                    return lo[0], hi[0]
            if len(pts) >= 2:
                (sa, fa), (sb, fb) = pts[0], pts[-1]
                k = (fb - fa) / (sb - sa) if sb > sa else 0.2
            else:
                k = 0.2            # final SoC per unit EF, order of magnitude measured on the CCBC
            k = min(max(k, 0.05), 0.5)
            near = min(pts, key=lambda p: abs(p[1] - target))
            step = 1.5 * (target - near[1]) / k          # overshoot to get a bracket in one run
            step = math.copysign(max(abs(step), 0.02), step)
            s_new = min(max(near[0] + step, s_lo), s_hi) if attempt == 0 else (s_hi if step > 0 else s_lo)
            if s_new in cache:
                s_new = s_lo if step < 0 else s_hi
                if s_new in cache:
                    raise ValueError(f'target SoC {target} outside what s in [{s_lo}, {s_hi}] reaches '
                                     f'({min(p[1] for p in pts):.4f} .. {max(p[1] for p in pts):.4f})')
            run(s_new)
        raise Budget()

    out = {'driver': driver}
    if soc_max is not None and soc_max < target - tol and cache:
        best = max(cache.items(), key=lambda kv: (kv[1]['soc_final'], kv[0]))
        out.update(status='unreachable', s=best[0], soc_final=best[1]['soc_final'], converged=False,
                   metrics=best[1], message=f'the DP reaches at most SoC_f = {soc_max:.4f} < {target}: no constant '
                                            f'EF can; the known run ending highest is reported')
        out['log'] = [[s, cache[s]['soc_final'], cache[s]['xi_l_per_100km']] for s in sorted(cache)]
        out['fresh_runs'] = 0
        out['timing'] = {'wall_s': time.perf_counter() - w0, 'cpu_s': time.process_time() - c0}
        return out
    try:
        if not cache:
            run(0.5 * (s_lo + s_hi))
        a, b = bracket()
        hs = hindsight_ef(run, a, b, soc_target=target, tol=tol, max_iter=max(1, max_runs - len(fresh)))
        out.update(status='ok' if hs.converged else 'budget', s=hs.s, soc_final=hs.final_soc,
                   converged=bool(hs.converged), metrics=hs.result)
        if not hs.converged:
            out['message'] = f'bisection stopped after {len(fresh)} runs; the closest run is reported'
    except Budget:
        best = min(cache.items(), key=lambda kv: (abs(kv[1]['soc_final'] - target), kv[0]))
        out.update(status='budget', s=best[0], soc_final=best[1]['soc_final'], converged=False, metrics=best[1],
                   message=f'{max_runs} runs spent; the closest run is reported')
    except ValueError as exc:
        best = min(cache.items(), key=lambda kv: (abs(kv[1]['soc_final'] - target), kv[0]))
        out.update(status='failed', s=best[0], soc_final=best[1]['soc_final'], converged=False, metrics=best[1],
                   message=str(exc))
    out['log'] = [[s, cache[s]['soc_final'], cache[s]['xi_l_per_100km']] for s in sorted(cache)]
    out['fresh_runs'] = len(fresh)
    out['timing'] = {'wall_s': time.perf_counter() - w0, 'cpu_s': time.process_time() - c0}
    return out


# ================================================================================================== scheduling
@dataclass
class TaskDef:
    key: tuple
    deps: tuple
    build: object            # callable(done: dict) -> (fn, args) ; called when deps are done
    weight: float            # relative cost (1 = one offline run) for the ETA
    priority: int            # lower first (long critical-path tasks first)
    order: int = 0


class Progress:
    def __init__(self, total_tasks, total_weight, stream=sys.stderr):
        self.n, self.w = total_tasks, total_weight
        self.done_n, self.done_w = 0, 0.0
        self.t0 = time.monotonic()
        self.stream = stream

    def update(self, key, weight):
        self.done_n += 1
        self.done_w += weight
        el = time.monotonic() - self.t0
        eta = el * (self.w - self.done_w) / self.done_w if self.done_w > 0 else math.nan
        frac = self.done_w / self.w if self.w else 1.0
        bar = '#' * int(30 * frac) + '.' * (30 - int(30 * frac))
        name = ' '.join(str(k) for k in key)
        self.stream.write(f'\r  [{bar}] {self.done_n}/{self.n} runs  elapsed {_mmss(el)}  ETA {_mmss(eta)}  '
                          f'{name[:38]:<38}')
        if self.done_n == self.n:
            self.stream.write('\n')
        self.stream.flush()


def _mmss(s):
    if not math.isfinite(s):
        return '--:--'
    s = int(round(s))
    return f'{s // 60:d}:{s % 60:02d}'


def execute(tasks: list[TaskDef], jobs: int, progress: Progress | None = None) -> dict:
    """Run the task graph; results by key.  Ready tasks go out by (priority, order); at most ``jobs`` in flight
    (so a long task that becomes ready is not queued behind every short one)."""
    for i, t in enumerate(tasks):
        t.order = i
    pending = list(tasks)
    done: dict = {}

    def ready():
        r = [t for t in pending if all(d in done for d in t.deps)]
        return sorted(r, key=lambda t: (t.priority, t.order))

    if jobs <= 1:
        while pending:
            r = ready()
            if not r:
                raise RuntimeError(f'task graph stuck: {[t.key for t in pending]}')
            t = r[0]
            pending.remove(t)
            fn, args = t.build(done)
            done[t.key] = fn(*args)
            if progress:
                progress.update(t.key, t.weight)
        return done
    ctx = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as ex:
        inflight = {}
        while pending or inflight:
            for t in ready():
                if len(inflight) >= jobs:
                    break
                pending.remove(t)
                fn, args = t.build(done)
                inflight[ex.submit(fn, *args)] = t
            if not inflight:
                raise RuntimeError(f'task graph stuck: {[t.key for t in pending]}')
            fin, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for f in sorted(fin, key=lambda f: inflight[f].order):
                t = inflight.pop(f)
                done[t.key] = f.result()
                if progress:
                    progress.update(t.key, t.weight)
    return done


def ecms_guess(points, soc0, default_k=0.2):
    """(s_hat, k): the constant EF at which the ECMS would end at soc0 and dSoC_f/ds, from constant-EF runs
    [(s, SoC_f), ...] (linear through the two nearest; k clamped to [0.05, 0.5] per unit EF)."""
    pts = sorted(points)
    if not pts:
        return 0.0, 0.0
    if len(pts) >= 2 and pts[-1][0] > pts[0][0]:
        k = (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])
    else:
        k = default_k
    k = min(max(k, 0.05), 0.5)
    near = min(pts, key=lambda p: (abs(p[1] - soc0), p[0]))
    return near[0] + (soc0 - near[1]) / k, k


def plan_tasks(cfg: SweepConfig, variants: list[Variant], dp_opts: dict, figure_driver='moderate-3') -> list[TaskDef]:
    """The task graph, driver by driver (so that a driver's benchmarks can start while the next one's runs go):
    priority 0 = the runs the benchmarks need, 1 = the DP tasks (long; on the critical path), 2 = the rest."""
    tasks = []
    vkeys = [v.key for v in variants]
    demand_variant = _demand_variant(variants)
    const_ef = [k for k in vkeys if k.startswith('ecms_s')]
    fig_pair = ('ecms_s0', f'aecms_style_l{lam_key(0.15)}')
    for d in cfg.drivers:
        for v in variants:
            want = []
            if cfg.dp_enabled and v.key == demand_variant:
                want.append(f'demand:{cfg.dp_demand_source}')
            if v.key in const_ef or v.key in fig_pair:
                want.append('series')
            if d == figure_driver and v.key in fig_pair:
                want.append('trace')
            spec_kw = dict(vars(v.spec(d, cfg)))
            prio = 0 if (v.key == demand_variant or v.key in const_ef) else 2
            tasks.append(TaskDef(('run', d, v.key), (), _const(task_run, spec_kw, tuple(want)), 1.0, prio))
        if cfg.dp_enabled:
            tasks.append(TaskDef(('dp', d), (('run', d, demand_variant),), _dp_builder(d, cfg, dp_opts, demand_variant),
                                 2.5, 1))
        if cfg.hindsight_enabled:      # after the DP: no search when the DP says SoC_f = 0.6 is out of reach
            deps = tuple(('run', d, k) for k in const_ef) + ((('dp', d),) if cfg.dp_enabled else ())
            tasks.append(TaskDef(('hindsight', d), deps, _hs_builder(d, cfg, const_ef), 1.5, 2))
        if cfg.dp_enabled:
            deps = (('dp', d),) + tuple(('run', d, k) for k in vkeys) + \
                ((('hindsight', d),) if cfg.hindsight_enabled else ())
            tasks.append(TaskDef(('dp_equal', d), deps,
                                 _eq_builder(d, cfg, dp_opts, demand_variant, variants, const_ef), 3.0, 1))
    return tasks


def _const(fn, *args):
    return lambda done: (fn, args)


def _points(done, d, const_ef):
    return [(done[('run', d, k)]['metrics']['s0_used'], done[('run', d, k)]['metrics']['soc_final'])
            for k in const_ef if ('run', d, k) in done]


def _dp_builder(d, cfg, dp_opts, demand_variant):
    def build(done):
        demand = done[('run', d, demand_variant)]['demand']
        return task_dp, (demand, cfg.soc0, dp_opts, cfg.dp_lambda_max_ef, cfg.vehicle, cfg.cycle)
    return build


def _hs_builder(d, cfg, const_ef):
    def build(done):
        known = [(done[('run', d, k)]['metrics']['s0_used'], done[('run', d, k)]['metrics']) for k in const_ef]
        base = {'cycle': cfg.cycle, 't_end': cfg.t_end, 'soc0': cfg.soc0, 'vehicle_config': cfg.vehicle}
        dp = done.get(('dp', d))
        return task_hindsight, (d, base, known, cfg.hs_s_lo, cfg.hs_s_hi, cfg.hs_soc_target, cfg.hs_tol,
                                cfg.hs_max_runs, dp['soc_max'] if dp else None)
    return build


def equal_soc_targets(cfg, variants, metrics_of_driver):
    """[(variant, final SoC)] that get a DP fuel at equal final SoC (all, ECMS(s0) + the best AECMS-style, none)."""
    if cfg.equal_soc == 'none':
        return []
    if cfg.equal_soc == 'all':
        names = [v.key for v in variants]
    else:
        style = [v.key for v in variants if v.strategy == 'aecms_style']
        names = [k for k in ('ecms_s0',) if k in metrics_of_driver]
        if style:
            names.append(min(style, key=lambda k: (metrics_of_driver[k]['xi_l_per_100km'], k)))
    return [(k, float(metrics_of_driver[k]['soc_final'])) for k in names]


def _eq_builder(d, cfg, dp_opts, demand_variant, variants, const_ef):
    def build(done):
        dp = done[('dp', d)]
        mets = {v.key: done[('run', d, v.key)]['metrics'] for v in variants}
        targets = equal_soc_targets(cfg, variants, mets)
        hs = done.get(('hindsight', d))
        if cfg.equal_soc != 'none' and hs is not None and hs.get('metrics') and hs['status'] in ('ok', 'budget'):
            targets.append(('hindsight_ecms', float(hs['metrics']['soc_final'])))
        _, k = ecms_guess(_points(done, d, const_ef), cfg.soc0)
        demand = done[('run', d, demand_variant)]['demand']
        return task_dp_equal, (demand, cfg.soc0, dp_opts, dp['frontier'], targets, k or 0.2, cfg.dp_frontier_max_gap,
                               cfg.dp_max_solves, dp['soc_max'], cfg.dp_lambda_max_ef, cfg.vehicle, cfg.cycle,
                               cfg.dp_frontier_max_bracket)
    return build


# ================================================================================================== claims
REPRODUCED, PARTLY, NOT, NA = 'reproduced', 'partly reproduced', 'NOT reproduced', 'not evaluated'
PASS, FAIL = 'pass', 'FAIL'


def _get(metrics, d, v, key):
    try:
        x = metrics[d][v][key]
    except (KeyError, TypeError):
        return None
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def spearman(x, y):
    from scipy.stats import spearmanr
    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return math.nan
    return float(spearmanr(x, y).statistic)


def _combine(subs):
    ok = [s['ok'] for s in subs]
    if any(o is None for o in ok):
        return NA
    if all(ok):
        return REPRODUCED
    return NOT if not any(ok) else PARTLY


def claim1_aggressiveness(metrics, drivers, variant, rho_min=0.7):
    """More aggressive (ground-truth share) -> more mech. braking force and energy, lower final SoC, more engine
    on/off switching, higher xi, under constant-EF ECMS: Spearman rho of each against the aggressive share has
    the claimed sign and |rho| >= rho_min (5 drivers: at most ~one pair out of order)."""
    items = (('mean_mech_brake_force_kn', +1, 'mean mechanical braking force'),
             ('mech_brake_energy_j', +1, 'mechanical braking energy'),
             ('soc_final', -1, 'final SoC'), ('engine_on_off_count', +1, 'engine on/off switches'),
             ('xi_l_per_100km', +1, 'ξ'))
    share = [_get(metrics, d, variant, 'truth_aggressive_share') for d in drivers]
    subs = []
    for key, sign, name in items:
        vals = [_get(metrics, d, variant, key) for d in drivers]
        if any(v is None for v in vals + share) or len(drivers) < 3:
            subs.append({'what': name, 'ok': None, 'rho': None})
            continue
        rho = spearman(share, vals)
        subs.append({'what': name, 'metric': key, 'expected_sign': sign, 'rho': rho,
                     'ok': bool(math.isfinite(rho) and sign * rho >= rho_min),
                     'values': dict(zip(drivers, vals))})
    return {'id': 1, 'title': 'more aggressive → more mech. braking force/energy, lower SoC_f, more on/off, higher ξ '
                              f'(constant-EF ECMS, {variant})', 'variant': variant,
            'aggressive_share': dict(zip(drivers, share)), 'subclaims': subs, 'verdict': _combine(subs)}


def _groups(drivers, groups):
    mod = [d for d in drivers if groups.get(d) == 'moderate']
    agg = [d for d in drivers if groups.get(d) == 'aggressive']
    return mod, agg


def claim2_moderate_charging(metrics, drivers, groups, variant, soc_ref=SOC_REF):
    """Moderate drivers: more driving-charging time than every aggressive driver, and final SoC > SoC_ref."""
    mod, agg = _groups(drivers, groups)
    dc = {d: _get(metrics, d, variant, 'share_driving_charging') for d in drivers}
    soc = {d: _get(metrics, d, variant, 'soc_final') for d in drivers}
    if not mod or not agg or any(dc[d] is None or soc[d] is None for d in drivers):
        subs = [{'what': 'driving-charging share moderate > aggressive', 'ok': None},
                {'what': 'moderate final SoC > SoC_ref', 'ok': None}]
    else:
        subs = [{'what': 'driving-charging share: every moderate > every aggressive',
                 'ok': min(dc[d] for d in mod) > max(dc[d] for d in agg),
                 'min_moderate': min(dc[d] for d in mod), 'max_aggressive': max(dc[d] for d in agg),
                 'mean_moderate': float(np.mean([dc[d] for d in mod])),
                 'mean_aggressive': float(np.mean([dc[d] for d in agg]))},
                {'what': f'every moderate driver over-charges (SoC_f > {soc_ref})',
                 'ok': all(soc[d] > soc_ref for d in mod), 'soc_final': {d: soc[d] for d in mod}}]
    return {'id': 2, 'title': f'moderate drivers: more driving-charging, over-charge the battery ({variant})',
            'variant': variant, 'driving_charging_share': dc, 'soc_final': soc, 'subclaims': subs,
            'verdict': _combine(subs)}


def claim3_style_lowers_xi(metrics, drivers, groups, base, style):
    """AECMS-style xi < ECMS xi for every driver; mean improvement of moderate > of aggressive drivers."""
    mod, agg = _groups(drivers, groups)
    imp = {}
    for d in drivers:
        b, s = _get(metrics, d, base, 'xi_l_per_100km'), _get(metrics, d, style, 'xi_l_per_100km')
        imp[d] = None if b is None or s is None else 100.0 * (b - s) / b
    if any(v is None for v in imp.values()) or not mod or not agg:
        subs = [{'what': 'lower ξ for every driver', 'ok': None}, {'what': 'moderate gain more', 'ok': None}]
    else:
        mm, ma = float(np.mean([imp[d] for d in mod])), float(np.mean([imp[d] for d in agg]))
        subs = [{'what': 'AECMS-style ξ < ECMS ξ for every driver', 'ok': all(v > 0 for v in imp.values()),
                 'n_lower': sum(v > 0 for v in imp.values()), 'n': len(imp)},
                {'what': 'mean improvement moderate > aggressive', 'ok': mm > ma, 'mean_moderate_pct': mm,
                 'mean_aggressive_pct': ma}]
    return {'id': 3, 'title': f'AECMS-style lowers ξ for every driver, more for moderate ({style} vs {base})',
            'base': base, 'style': style, 'improvement_pct': imp, 'subclaims': subs, 'verdict': _combine(subs)}


def claim4_soc_towards_ref(metrics, drivers, base, style, soc_ref=SOC_REF):
    """|SoC_f - SoC_ref| smaller under AECMS-style than under ECMS, for every driver."""
    dev = {}
    for d in drivers:
        b, s = _get(metrics, d, base, 'soc_final'), _get(metrics, d, style, 'soc_final')
        dev[d] = None if b is None or s is None else (abs(b - soc_ref), abs(s - soc_ref))
    if any(v is None for v in dev.values()):
        subs = [{'what': '|SoC_f − SoC_ref| smaller', 'ok': None}]
    else:
        n = sum(s < b for b, s in dev.values())
        subs = [{'what': '|SoC_f − SoC_ref| smaller under AECMS-style for every driver', 'ok': n == len(dev),
                 'n_closer': n, 'n': len(dev)}]
        if 0 < n < len(dev):
            subs[0]['ok'] = False
            subs.append({'what': 'closer for the majority of drivers', 'ok': n > len(dev) / 2})
    return {'id': 4, 'title': f'AECMS-style moves SoC_f towards SoC_ref ({style} vs {base})', 'base': base,
            'style': style, 'abs_deviation': {d: {'ecms': v[0], 'style': v[1]} if v else None
                                              for d, v in dev.items()},
            'subclaims': subs, 'verdict': _combine(subs)}


def claim5_braking_energy(metrics, drivers, groups, base, style):
    """Mechanical braking energy lower under AECMS-style (its Eq. 31 overload rule) for every aggressive driver."""
    mod, agg = _groups(drivers, groups)
    ch = {}
    for d in drivers:
        b, s = _get(metrics, d, base, 'mech_brake_energy_j'), _get(metrics, d, style, 'mech_brake_energy_j')
        ch[d] = None if b is None or s is None or b <= 0 else 100.0 * (s - b) / b
    if not agg or any(ch[d] is None for d in agg):
        subs = [{'what': 'lower mech. braking energy for aggressive drivers', 'ok': None}]
    else:
        subs = [{'what': 'mech. braking energy lower for every aggressive driver', 'ok': all(ch[d] < 0 for d in agg),
                 'change_pct': {d: ch[d] for d in agg}}]
    return {'id': 5, 'title': f'the braking overload rule lowers mech. braking energy of aggressive drivers '
                              f'({style} vs {base})', 'base': base, 'style': style, 'change_pct': ch,
            'subclaims': subs, 'verdict': _combine(subs)}


def check_calibration(metrics, drivers, groups, variant, lo=30.0, hi=50.0):
    mod, _ = _groups(drivers, groups)
    xi = {d: _get(metrics, d, variant, 'xi_l_per_100km') for d in mod}
    ok = None if not mod or any(v is None for v in xi.values()) else all(lo <= v <= hi for v in xi.values())
    return {'id': 'calibration', 'title': f'ECMS ξ of the moderate drivers in [{lo:g}, {hi:g}] L/100 km ({variant}; '
                                          'paper Table III: 39.75 / 42.03)', 'values': xi, 'variant': variant,
            'verdict': NA if ok is None else (PASS if ok else FAIL)}


def check_style_near_dp(gaps, drivers, style, limit=3.0):
    """AECMS-style (best lambda) within ``limit`` % of DP: (a) on xi vs the DP at SoC0 (drivers where reachable),
    (a*) on xi vs the xi-optimal DP, (b) on fuel at equal final SoC (the verdict: fuel against fuel)."""
    out = {'id': 'dp_gap', 'title': f'AECMS-style ({style}) within {limit:g} % of DP', 'style': style}
    for way in ('xi', 'xi_min', 'fuel_equal_soc'):
        vals = {d: gaps.get(d, {}).get(style, {}).get(f'gap_{way}_pct') for d in drivers}
        have = {d: v for d, v in vals.items() if v is not None and math.isfinite(v)}
        out[f'gap_{way}_pct'] = vals
        out[f'verdict_{way}'] = NA if not have else (PASS if all(v <= limit for v in have.values()) else FAIL)
        out[f'n_{way}'] = len(have)
    out['verdict'] = out['verdict_fuel_equal_soc'] if out['verdict_fuel_equal_soc'] != NA else out['verdict_xi_min']
    return out


def _delta1_plugins(variants) -> tuple:
    """Plug-in strategies without the style braking overload (δ = 1, like ECMS): the DP bounds them too."""
    from hev_ecms_controller.registry import strategy_info
    return tuple(v.strategy for v in variants if v.strategy not in STRATEGY_TOKENS
                 and not strategy_info(v.strategy)['style_regen'])


def check_dp_lower_bound(gaps, drivers, names, tol_pct=0.05):
    """Self-check of the DP: a strategy whose regeneration is among the DP's choices (every strategy for the default
    delta = 1.2; ECMS, AECMS-SoC and the hindsight ECMS for delta = 1) on the same trajectory cannot burn less than
    the DP at its own final SoC (gap (b) >= 0, up to the frontier bracket and ``tol_pct``)."""
    viol, worst = {}, None
    for d in drivers:
        for n in names:
            g = gaps.get(d, {}).get(n)
            if not g or g.get('gap_fuel_equal_soc_pct') is None:
                continue
            br = 100.0 * (g.get('dp_bracket_g') or 0.0) / g['fuel_dp_equal_soc_g']
            v = g['gap_fuel_equal_soc_pct']
            worst = v if worst is None else min(worst, v)
            if v < -(br + tol_pct):
                viol[f'{d}/{n}'] = v
    return {'id': 'dp_lower_bound', 'title': 'DP at equal final SoC ≤ every strategy whose regeneration is among the '
                                             'DP\'s choices (' + ', '.join(names) + '): the benchmark is a lower bound',
            'values': viol if viol else {'lowest gap (b) [%]': worst},
            'verdict': NA if worst is None else (PASS if not viol else FAIL)}


def check_style_soc_end(metrics, drivers, variant, soc_ref=SOC_REF, tol=0.02):
    vals = {d: _get(metrics, d, variant, 'soc_final') for d in drivers}
    ok = None if any(v is None for v in vals.values()) else all(abs(v - soc_ref) <= tol for v in vals.values())
    return {'id': 'style_soc_end', 'title': f'{variant} ends within ±{tol:g} of SoC_ref = {soc_ref:g}',
            'values': vals, 'verdict': NA if ok is None else (PASS if ok else FAIL)}


def best_lambda(metrics, drivers, variants):
    """The single AECMS-style lambda with the lowest mean xi over the drivers (ties: the smaller lambda): one
    setting for every driver, as the paper's lambda = 0.15 (Table IV)."""
    style = [v for v in variants if v.strategy == 'aecms_style']
    best = None
    for v in sorted(style, key=lambda v: v.lambda_style):
        xs = [_get(metrics, d, v.key, 'xi_l_per_100km') for d in drivers]
        if any(x is None for x in xs):
            continue
        m = float(np.mean(xs))
        if best is None or m < best[1]:
            best = (v, m)
    return best[0] if best else None


# ================================================================================================== tables
PAPER_TABLE_III = [  # PAPER_NOTES §4, Table III (ECMS, s = 2.5)
    dict(driver='paper #1', truth_aggressive_share=0.1299, xi_l_per_100km=39.75, soc_final=0.630,
         engine_on_off_count=96, share_driving_charging=0.274, share_hybrid=0.121, share_regen_braking=0.268,
         mean_mech_brake_force_kn=3.08, mech_brake_energy_j=1.86e7),
    dict(driver='paper #2', truth_aggressive_share=0.2763, xi_l_per_100km=42.03, soc_final=0.597,
         engine_on_off_count=126, share_driving_charging=0.209, share_hybrid=0.173, share_regen_braking=0.302,
         mean_mech_brake_force_kn=3.72, mech_brake_energy_j=2.35e7),
    dict(driver='paper #3', truth_aggressive_share=0.7305, xi_l_per_100km=47.59, soc_final=0.513,
         engine_on_off_count=244, share_driving_charging=0.089, share_hybrid=0.233, share_regen_braking=0.336,
         mean_mech_brake_force_kn=5.03, mech_brake_energy_j=3.33e7),
]
PAPER_TABLE_IV = {  # PAPER_NOTES §4, Tables IV-V: ECMS (s0 = 2.6) -> AECMS-style at lambda 0.05 / 0.10 / 0.15
    'paper moderate #1': (42.42, 40.98, 39.17, 37.02), 'paper moderate #2': (43.84, 42.88, 41.96, 41.13),
    'paper moderate #3': (42.54, 41.49, 40.55, 39.39), 'paper aggressive #1': (48.04, 47.10, 47.20, 47.14),
    'paper aggressive #2': (41.54, 41.04, 40.08, 40.75)}


@dataclass
class Column:
    key: str
    header: str
    fmt: str = '{:.2f}'
    scale: float = 1.0


def _cell(v, c: Column):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '—'
    if isinstance(v, str):
        return v
    if c.fmt == '{:d}':
        return str(int(round(v)))
    return c.fmt.format(v * c.scale)


def md_table(cols: list[Column], rows: list[dict]) -> str:
    head = '| ' + ' | '.join(c.header for c in cols) + ' |\n|' + '---|' * len(cols) + '\n'
    return head + '\n'.join('| ' + ' | '.join(_cell(r.get(c.key), c) for c in cols) + ' |' for r in rows) + '\n'


def write_csv(path: Path, cols: list[Column], rows: list[dict]):
    with open(path, 'w', newline='') as f:
        w = csv.writer(f, lineterminator='\n')
        w.writerow([c.key for c in cols])
        for r in rows:
            w.writerow(['' if r.get(c.key) is None else (repr(r[c.key]) if isinstance(r[c.key], float)
                                                          else r[c.key]) for c in cols])


TABLE_III_COLS = [
    Column('driver', 'driver', '{}'), Column('truth_aggressive_share', 'aggressive share (truth) [%]', '{:.1f}', 100),
    Column('xi_l_per_100km', 'ξ [L/100 km]'), Column('soc_final', 'final SoC', '{:.3f}'),
    Column('engine_on_off_count', 'engine on/off', '{:d}'),
    Column('share_driving_charging', 'driving-charging [%]', '{:.1f}', 100),
    Column('share_hybrid', 'hybrid [%]', '{:.1f}', 100), Column('share_regen_braking', 'regen. braking [%]', '{:.1f}', 100),
    Column('mean_mech_brake_force_kn', 'mean mech. braking force [kN]'),
    Column('mech_brake_energy_j', 'mech. braking energy [10⁶ J]', '{:.2f}', 1e-6)]


def table_iii(metrics, drivers, variant):
    rows = [dict(metrics[d][variant], driver=d) for d in drivers if variant in metrics.get(d, {})]
    return rows, [dict(r) for r in PAPER_TABLE_III]


def table_iv(metrics, drivers, variants):
    style = sorted([v for v in variants if v.strategy == 'aecms_style'], key=lambda v: v.lambda_style)
    cols = [Column('driver', 'driver', '{}'), Column('xi_ecms', 'ξ ECMS(s0) [L/100 km]')]
    for v in style:
        cols += [Column(f'xi_{v.key}', f'ξ λ={v.lambda_style:g}'), Column(f'imp_{v.key}', 'impr. [%]', '{:+.2f}')]
    rows = []
    for d in drivers:
        b = _get(metrics, d, 'ecms_s0', 'xi_l_per_100km')
        r = {'driver': d, 'xi_ecms': b}
        for v in style:
            x = _get(metrics, d, v.key, 'xi_l_per_100km')
            r[f'xi_{v.key}'] = x
            r[f'imp_{v.key}'] = None if b is None or x is None else 100.0 * (b - x) / b
        rows.append(r)
    paper = []
    lam_paper = (0.05, 0.10, 0.15)
    for name, vals in PAPER_TABLE_IV.items():
        r = {'driver': name, 'xi_ecms': vals[0]}
        for v in style:
            if v.lambda_style in lam_paper:
                x = vals[1 + lam_paper.index(v.lambda_style)]
                r[f'xi_{v.key}'] = x
                r[f'imp_{v.key}'] = 100.0 * (vals[0] - x) / vals[0]
        paper.append(r)
    return cols, rows, paper


TABLE_V_COLS = [Column('driver', 'driver', '{}'), Column('soc_ecms', 'SoC_f ECMS', '{:.3f}'),
                Column('soc_style', 'SoC_f AECMS-style', '{:.3f}'),
                Column('dc_ecms', 'driving-charging ECMS [%]', '{:.1f}', 100),
                Column('dc_style', 'driving-charging AECMS-style [%]', '{:.1f}', 100),
                Column('emech_ecms', 'mech. braking energy ECMS [10⁶ J]', '{:.3f}', 1e-6),
                Column('emech_style', 'mech. braking energy AECMS-style [10⁶ J]', '{:.3f}', 1e-6),
                Column('emech_change_pct', 'change [%]', '{:+.2f}')]


def table_v(metrics, drivers, style_key):
    rows = []
    for d in drivers:
        g = lambda v, k: _get(metrics, d, v, k)  # noqa: E731
        be, se = g('ecms_s0', 'mech_brake_energy_j'), g(style_key, 'mech_brake_energy_j')
        rows.append({'driver': d, 'soc_ecms': g('ecms_s0', 'soc_final'), 'soc_style': g(style_key, 'soc_final'),
                     'dc_ecms': g('ecms_s0', 'share_driving_charging'),
                     'dc_style': g(style_key, 'share_driving_charging'), 'emech_ecms': be, 'emech_style': se,
                     'emech_change_pct': None if be is None or se is None or be <= 0 else 100.0 * (se - be) / be})
    return rows


GAP_COLS = [Column('driver', 'driver', '{}'), Column('variant', 'strategy', '{}'),
            Column('xi_l_per_100km', 'ξ [L/100 km]'),
            Column('gap_xi_pct', 'gap (a) ξ vs DP at SoC0 [%]', '{:+.2f}'),
            Column('gap_xi_min_pct', 'gap (a*) ξ vs DP min-ξ [%]', '{:+.2f}'),
            Column('fuel_g', 'fuel [g]', '{:.1f}'), Column('soc_final', 'SoC_f', '{:.4f}'),
            Column('fuel_dp_equal_soc_g', 'DP fuel at that SoC_f [g]', '{:.1f}'),
            Column('dp_bracket_g', '± [g]', '{:.2f}'),
            Column('gap_fuel_equal_soc_pct', 'gap (b) fuel at equal SoC_f [%]', '{:+.2f}'),
            Column('dp_lambda_ef', 'DP marginal value of charge there (EF)', '{:.3f}'),
            Column('traj_dev_mps', 'max |Δv| to the DP demand run [m/s]', '{:.1e}')]


def assemble_dp(dp_task, eq_task):
    """One driver's DP results: the xi-optimal solve, the highest reachable SoC_f, the optimum at SoC_f = SoC0
    (from the frontier, if reachable), solves and wall time."""
    out = {k: dp_task[k] for k in ('xi_opt', 'soc_max', 'lambda_max_ef', 'grid', 'distance_km', 'soc0')}
    t = (eq_task or {}).get('targets', {}).get('__soc0__')
    out['at_soc0'] = dict(t, reachable=True) if t is not None and math.isfinite(t.get('fuel_dp_g', math.nan)) else {
        'reachable': False}
    out['n_solves'] = dp_task['n_solves'] + (eq_task or {}).get('n_solves', 0)
    out['frontier'] = (eq_task or {}).get('frontier', dp_task['frontier'])
    out['timing'] = {'wall_s': dp_task['timing']['wall_s'] + (eq_task or {}).get('timing', {}).get('wall_s', 0.0),
                     'cpu_s': dp_task['timing']['cpu_s'] + (eq_task or {}).get('timing', {}).get('cpu_s', 0.0)}
    return out


def _pct(x, ref):
    return None if x is None or ref is None or not (ref > 0) else 100.0 * (x - ref) / ref


def gap_rows(metrics, drivers, variants, dpx, dp_eq, hindsight):
    """Gap of every strategy (and the hindsight-best EF) to the DP: (a) on xi against the DP that ends at SoC0
    (where reachable), (a*) on xi against the xi-optimal DP, (b) on fuel at equal final SoC."""
    rows, gaps = [], {}
    for d in drivers:
        if d not in dpx:
            continue
        p = dpx[d]
        xi0 = p['at_soc0'].get('xi_l_per_100km') if p['at_soc0']['reachable'] else None
        xim = p['xi_opt']['xi_l_per_100km']
        entries = [(v.key, metrics[d].get(v.key)) for v in variants]
        if d in hindsight and hindsight[d].get('metrics') and hindsight[d]['status'] in ('ok', 'budget'):
            entries.append(('hindsight_ecms', hindsight[d]['metrics']))
        for name, m in entries:
            if m is None:
                continue
            eq = dp_eq.get(d, {}).get('targets', {}).get(name) or {}
            f_eq = eq.get('fuel_dp_g')
            f_eq = f_eq if f_eq is not None and math.isfinite(f_eq) else None
            br = 0.5 * (eq['upper_g'] - eq['lower_g']) if eq and math.isfinite(eq.get('upper_g', math.nan)) else None
            r = {'driver': d, 'variant': name, 'xi_l_per_100km': m['xi_l_per_100km'],
                 'gap_xi_pct': _pct(m['xi_l_per_100km'], xi0), 'gap_xi_min_pct': _pct(m['xi_l_per_100km'], xim),
                 'fuel_g': m['fuel_g'], 'soc_final': m['soc_final'], 'fuel_dp_equal_soc_g': f_eq, 'dp_bracket_g': br,
                 'gap_fuel_equal_soc_pct': _pct(m['fuel_g'], f_eq), 'dp_lambda_ef': eq.get('lambda_as_ef'),
                 'dp_status': eq.get('status'), 'traj_dev_mps': m.get('traj_max_speed_dev_mps')}
            rows.append(r)
            gaps.setdefault(d, {})[name] = r
        if xi0 is not None:
            a = p['at_soc0']
            rows.append({'driver': d, 'variant': 'DP (SoC_f = SoC0)', 'xi_l_per_100km': xi0, 'gap_xi_pct': 0.0,
                         'gap_xi_min_pct': _pct(xi0, xim), 'fuel_g': a['fuel_dp_g'], 'soc_final': a['soc_target'],
                         'fuel_dp_equal_soc_g': a['fuel_dp_g'], 'gap_fuel_equal_soc_pct': 0.0,
                         'dp_bracket_g': 0.5 * (a['upper_g'] - a['lower_g']),
                         'dp_lambda_ef': a.get('lambda_as_ef'), 'traj_dev_mps': 0.0})
        rows.append({'driver': d, 'variant': 'DP (min ξ)', 'xi_l_per_100km': xim, 'gap_xi_pct': _pct(xim, xi0),
                     'gap_xi_min_pct': 0.0, 'fuel_g': p['xi_opt']['fuel_g'], 'soc_final': p['xi_opt']['soc_final'],
                     'fuel_dp_equal_soc_g': p['xi_opt']['fuel_g'], 'gap_fuel_equal_soc_pct': 0.0,
                     'dp_lambda_ef': p['xi_opt']['lambda_as_ef'], 'traj_dev_mps': 0.0})
    return rows, gaps


BENCH_COLS = [Column('driver', 'driver', '{}'),
              Column('dp_min_xi', 'DP min-ξ: ξ [L/100 km]'), Column('dp_min_fuel_g', 'fuel [g]', '{:.1f}'),
              Column('dp_min_soc_final', 'SoC_f', '{:.4f}'),
              Column('dp_soc_max', 'highest reachable SoC_f', '{:.4f}'),
              Column('dp0_fuel_g', 'DP at SoC0: fuel [g]', '{:.1f}'), Column('dp0_pm_g', '± [g]', '{:.1f}'),
              Column('dp0_xi', 'ξ [L/100 km]'),
              Column('dp0_lambda_ef', 'λ as EF', '{:.3f}'),
              Column('dp_solves', 'DP solves', '{:d}'), Column('dp_wall_s', 'DP wall [s]', '{:.1f}'),
              Column('dp_grid', 'DP grid', '{}'), Column('hs_s', 'hindsight s*', '{:.4f}'),
              Column('hs_soc_final', 'hindsight SoC_f', '{:.4f}'), Column('hs_xi', 'hindsight ξ'),
              Column('hs_fuel_g', 'hindsight fuel [g]', '{:.1f}'), Column('hs_runs', 'hindsight runs', '{:d}'),
              Column('hs_status', 'hindsight status', '{}')]


def bench_rows(drivers, dpx, hindsight):
    rows = []
    for d in drivers:
        r = {'driver': d}
        if d in dpx:
            p = dpx[d]
            g = p['grid']
            a = p['at_soc0']
            r.update(dp_min_xi=p['xi_opt']['xi_l_per_100km'], dp_min_fuel_g=p['xi_opt']['fuel_g'],
                     dp_min_soc_final=p['xi_opt']['soc_final'], dp_soc_max=p['soc_max'],
                     dp0_fuel_g=a.get('fuel_dp_g') if a['reachable'] else 'unreachable',
                     dp0_xi=a.get('xi_l_per_100km'), dp0_lambda_ef=a.get('lambda_as_ef'),
                     dp0_pm_g=0.5 * (a['upper_g'] - a['lower_g']) if a['reachable'] else None,
                     dp_solves=p['n_solves'], dp_wall_s=p['timing']['wall_s'],
                     dp_grid=f"{g['n_soc']} SoC pts h={g['h']:.4f} [{g['soc_lo']:.3f},{g['soc_hi']:.3f}], "
                             f"{g['n_controls']} ctrl, {g['steps']}×{g['dt_s']:g} s")
        if d in hindsight:
            h = hindsight[d]
            r.update(hs_s=h['s'], hs_soc_final=h['soc_final'], hs_xi=h['metrics']['xi_l_per_100km'],
                     hs_fuel_g=h['metrics']['fuel_g'], hs_runs=h['fresh_runs'],
                     hs_status=h['status'] + ('' if h['converged'] or h['status'] != 'ok' else ' (not converged)'))
        rows.append(r)
    return rows


# ================================================================================================== figures
def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def fig_ecms_soc_fuel(out, series, drivers, variant, dp_series=None):
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for i, d in enumerate(drivers):
        s = series[d]
        col = f'C{i}'
        axs[0].plot(s['t'], s['soc'], color=col, lw=0.9, label=f'{d} {variant}')
        axs[1].plot(s['t'], s['fuel_g'] / 1000.0, color=col, lw=0.9, label=f'{d} {variant}')
        if dp_series and d in dp_series:
            axs[0].plot(dp_series[d]['t'], dp_series[d]['soc'], color=col, lw=0.7, ls='--', label=f'{d} DP')
            axs[1].plot(dp_series[d]['t'], dp_series[d]['fuel_g'] / 1000.0, color=col, lw=0.7, ls='--')
    axs[0].axhline(SOC_REF, color='k', lw=0.6, ls=':')
    axs[0].set(ylabel='SoC', title=f'SoC and cumulative fuel under constant-EF ECMS ({variant}), cf. Fig. 12')
    axs[1].set(xlabel='time [s]', ylabel='fuel [kg]')
    axs[0].legend(fontsize=7, ncol=2)
    return _save(fig, out, 'fig12_ecms_soc_fuel.png')


def fig_xi_bars(out, metrics, drivers, variants, dp, hindsight):
    plt = _plt()
    names = [v.key for v in variants] + (['hindsight_ecms'] if hindsight else []) + (['DP'] if dp else [])
    labels = {'DP': 'DP (min ξ)'}
    fig, ax = plt.subplots(figsize=(12, 4.8))
    w = 0.85 / len(names)
    x = np.arange(len(drivers))
    for i, n in enumerate(names):
        vals = []
        for d in drivers:
            if n == 'DP':
                vals.append(dp[d]['xi_opt']['xi_l_per_100km'] if d in dp else np.nan)
            elif n == 'hindsight_ecms':
                vals.append(hindsight[d]['metrics']['xi_l_per_100km'] if d in hindsight and
                            hindsight[d]['status'] in ('ok', 'budget') else np.nan)
            else:
                vals.append(_get(metrics, d, n, 'xi_l_per_100km') or np.nan)
        ax.bar(x + i * w, vals, w, label=labels.get(n, n), color='k' if n == 'DP' else None)
    ax.set_xticks(x + w * (len(names) - 1) / 2, drivers)
    xis = np.array([_get(metrics, d, v.key, 'xi_l_per_100km') or np.nan for d in drivers for v in variants], float)
    if np.isfinite(xis).any():       # a slice where the bus never moved has no ξ at all (distance 0)
        ax.set_ylim(0.9 * np.nanmin(xis), None)
    ax.set(ylabel='ξ [L/100 km] (Eq. 33)', title='Equivalent fuel consumption per driver and strategy')
    ax.legend(fontsize=7, ncol=4)
    return _save(fig, out, 'xi_per_driver.png')


def fig_gaps(out, gaps, drivers, names):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(13, 4.5), sharey=False)
    w = 0.85 / max(1, len(names))
    x = np.arange(len(drivers))
    for ax, key, title in ((axs[0], 'gap_xi_pct', '(a) gap on ξ, DP at SoC_f = SoC0'),
                           (axs[1], 'gap_fuel_equal_soc_pct', '(b) gap on fuel at equal SoC_f')):
        for i, n in enumerate(names):
            vals = [gaps.get(d, {}).get(n, {}).get(key) for d in drivers]
            ax.bar(x + i * w, [np.nan if v is None else v for v in vals], w, label=n)
        ax.axhline(0, color='k', lw=0.6)
        ax.axhline(3, color='grey', lw=0.6, ls='--')
        ax.set_xticks(x + w * (len(names) - 1) / 2, drivers, fontsize=8)
        ax.set(ylabel='gap to DP [%]', title=title)
    axs[0].legend(fontsize=7, ncol=2)
    return _save(fig, out, 'gap_to_dp.png')


def _save(fig, out, name):
    fig.tight_layout()
    fig.savefig(Path(out) / name, dpi=110)
    _plt().close(fig)
    return name


# ================================================================================================== report
def _claim_md(c):
    lines = [f"### Claim {c['id']}: {c['title']} — **{c['verdict']}**\n"]
    for s in c.get('subclaims', []):
        mark = {True: '✔', False: '✘', None: '?'}[s['ok']]
        extra = {k: v for k, v in s.items() if k not in ('what', 'ok')}
        lines.append(f"- {mark} {s['what']}: " + _fmt_dict(extra))
    if c.get('reason'):
        lines.append(f"\n*Likely reason:* {c['reason']}")
    return '\n'.join(lines) + '\n'


def _fmt_dict(d):
    parts = []
    for k, v in d.items():
        if isinstance(v, dict):
            parts.append(f"{k} = {{" + ', '.join(f'{a}: {_fv(b)}' for a, b in v.items()) + '}')
        else:
            parts.append(f'{k} = {_fv(v)}')
    return '; '.join(parts)


def _fv(v):
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, tuple):
        return '(' + ', '.join(_fv(x) for x in v) + ')'
    return str(v)


def _list(d, fmt='{:.3f}'):
    return ', '.join(f'{k}: ' + (fmt.format(v) if isinstance(v, (int, float)) else str(v)) for k, v in d.items())


def claim_reasons(claims, metrics, drivers, groups, gaps, style, dp, hindsight, fixed):
    """Likely reasons, computed from the runs and benchmarks, for what is not reproduced (or fails)."""
    mod, agg = _groups(drivers, groups)
    m = lambda d, v, k: _get(metrics, d, v, k)  # noqa: E731
    unreach = {d: dp[d]['soc_max'] for d in drivers if d in dp and not dp[d]['at_soc0']['reachable']}
    for c in claims:
        if c['verdict'] in (REPRODUCED, NA, PASS) and c['id'] != 'dp_gap':
            continue
        r = []
        if c['id'] == 1:
            bad = [s['what'] for s in c['subclaims'] if s['ok'] is False]
            r.append('not ordered with the aggressive share: ' + ', '.join(bad))
        if c['id'] == 2 and len(c['subclaims']) > 1 and c['subclaims'][1].get('ok') is False:
            hs = {d: hindsight[d]['s'] for d in mod if d in hindsight and hindsight[d]['status'] == 'ok'}
            r.append(f"under {c['variant']} no moderate driver over-charges (SoC_f "
                     + _list(c['subclaims'][1]['soc_final']) + ')')
            if hs:
                r.append('on our bus the constant EF that sustains the charge is higher than the paper\'s 2.5 ('
                         + _list(hs, '{:.3f}') + ' from the hindsight search), i.e. s = 2.5 under-values charge')
            um = {d: v for d, v in unreach.items() if d in mod}
            if um:
                r.append('for ' + ', '.join(um) + ' even the DP cannot end at SoC0 (highest SoC_f ' + _list(um)
                         + '): in their aggressive phases the pedal is floored, and the pedal map (Eq. 5 over the '
                         'hybrid\'s combined full-load torque) then makes the motor assist at its limit, which '
                         'no controller can refuse without missing the demand')
            if c['subclaims'][0].get('ok'):
                r.append(f"(the ordering itself holds: driving-charging {100 * c['subclaims'][0]['mean_moderate']:.1f}"
                         f" % moderate vs {100 * c['subclaims'][0]['mean_aggressive']:.1f} % aggressive, paper 27.4 / "
                         '20.9 vs 8.9 %)')
        if c['id'] in (3, 4):
            base, st = c['base'], c['style']
            socb = {d: m(d, base, 'soc_final') for d in drivers}
            efb = {d: m(d, base, 'ef_mean') for d in drivers}
            efs = {d: m(d, st, 'ef_mean') for d in drivers}
            dcb = {d: m(d, base, 'share_driving_charging') for d in mod}
            dcs = {d: m(d, st, 'share_driving_charging') for d in mod}
            if all(socb[d] is not None and socb[d] < SOC_REF + 0.01 for d in mod):
                r.append(f'the paper\'s premise is absent: under constant-EF {base} no moderate driver over-charges '
                         '(SoC_f ' + _list({d: socb[d] for d in mod}) + '; the paper\'s moderate driver #1 ended at '
                         '0.630 under its constant EF), so there is no surplus charge for a lower EF to save')
            if all(v is not None for v in list(efb.values()) + list(efs.values())):
                r.append(f'{st} lowers the mean EF for the moderate drivers (' + ', '.join(
                    f'{d}: {efb[d]:.3f} → {efs[d]:.3f}' for d in mod) + ') and so their driving-charging ('
                    + ', '.join(f'{d}: {100 * dcb[d]:.1f} → {100 * dcs[d]:.1f} %' for d in mod if dcb[d] is not None
                                and dcs[d] is not None) + '), deepening the deficit')
        if c['id'] == 3:
            b3 = {d: (gaps.get(d, {}).get(c['style'], {}).get('gap_fuel_equal_soc_pct'),
                      gaps.get(d, {}).get(c['base'], {}).get('gap_fuel_equal_soc_pct')) for d in drivers}
            lam = {d: gaps.get(d, {}).get(c['style'], {}).get('dp_lambda_ef') for d in drivers}
            if all(v is not None for v in lam.values()):
                r.append('Eq. 33 charges that deficit at an EF of 1/(η_e η_m) = 2.78, while the optimum\'s marginal '
                         'value of charge at those final SoCs is only ' + _list(lam, '{:.2f}')
                         + ' (DP co-state as an EF): on ξ the deficit costs more than the fuel it saved')
            if all(x is not None and y is not None for x, y in b3.values()):
                r.append('on fuel at equal final SoC (gap (b) to the DP) the AECMS-style is no worse than '
                         f"{c['base']}: " + ', '.join(f'{d}: {x:+.2f} % vs {y:+.2f} %' for d, (x, y) in b3.items()))
        if c['id'] == 5:
            r.append('the 1.2 overload applies only while the recognised level is aggressive and only where the rated '
                     'charging torque was the binding limit')
        if c['id'] == 'dp_gap':
            neg = {d: c['gap_fuel_equal_soc_pct'][d] for d in drivers
                   if (c['gap_fuel_equal_soc_pct'].get(d) or 0) < 0}
            if neg:
                r.append('negative gaps (' + _list(neg, '{:+.2f} %') + '): with a DP δ below 1.2, AECMS-style\'s 1.2 '
                         'overload recovers braking energy that DP may not, so it is no lower bound for it')
        if c['id'] == 'calibration':
            v = c['values']
            raw = {d: m(d, c.get('variant', ''), 'fuel_l_per_100km_raw') for d in v}
            if all(x is not None for x in raw.values()):
                r.append('fuel burnt alone is ' + _list(raw, '{:.1f}') + ' L/100 km; the rest of ξ is Eq. 33\'s '
                         'charge for the SoC deficit at 2.78 (SoC_f ' + _list({d: m(d, c['variant'], 'soc_final')
                                                                                for d in v}) + ')')
        if c['id'] == 'style_soc_end':
            if unreach:
                r.append('SoC_ref is out of reach for ' + ', '.join(unreach) + ' (DP highest SoC_f '
                         + _list(unreach) + ')')
            ok = [d for d in drivers if d not in unreach]
            if ok:
                r.append('for ' + ', '.join(ok) + ' (reachable) the SoC term k_soc (SoC_ref − SoC) of '
                         'config/ecms_controller.yaml (k_soc = 2) does not outweigh λ·S, which lowers the EF by '
                         'up to 0.45 while the driver is moderate')
        if c['id'] == 'dp_lower_bound':
            r.append('the DP is not converged for these cases (grid / boundary line): its gaps are not trustworthy')
        c['reason'] = '; '.join(r)


def compose_report(out, cfg, variants, metrics, drivers, groups, dp, dp_eq, hindsight, claims, checks, best,
                   timing, fig_names, per_run_fig_names, m3_table):
    md = ['# hev-sweep: offline batch of drivers × strategies × λ, DP optimum and hindsight-best EF\n',
          f"Vehicle `{Path(cfg.vehicle).stem if cfg.vehicle else 'city_bus_18t'}`, "
          f"cycle `{cfg.cycle}`{'' if cfg.t_end < 0 else f' (first {cfg.t_end:g} s)'}, drivers "
          f"{', '.join(drivers)}, strategies {', '.join(v.key for v in variants)}; SoC0 = {cfg.soc0}. "
          f"Wall time {timing['total_wall_s']:.1f} s on {timing['jobs']} process(es) "
          f"(task CPU {timing['task_cpu_s']:.1f} s). Sweep config: `{cfg.source}`; every run read the configuration "
          "snapshot `config/` of this folder (HEV_CONFIG_DIR).\n",
          'Paper values are the paper\'s own (its simulator and drivers): compare trends, not magnitudes.\n']
    fixed = next((v.key for v in variants if v.strategy == 'ecms' and v.s0 > 0), None)
    if fixed:
        rows, paper = table_iii(metrics, drivers, fixed)
        md.append(f'## Table III analogue — constant-EF ECMS ({fixed})\n')
        md.append(md_table(TABLE_III_COLS, rows + paper))
        md.append('(CSV: `table_iii.csv`; paper rows from PAPER_NOTES §4.)\n')
    if 'ecms_s0' in {v.key for v in variants}:
        s0s = sorted({round(metrics[d]['ecms_s0']['s0_used'], 6) for d in drivers if 'ecms_s0' in metrics[d]})
        cols, rows, paper = table_iv(metrics, drivers, variants)
        md.append(f'## Table IV analogue — ξ of ECMS(s0 = {", ".join(f"{s:.4f}" for s in s0s)}'
                  f'{", derived" if cfg.strategy_s0 <= 0 else ""}) vs AECMS-style\n')
        md.append(md_table(cols, rows + paper))
        md.append('(CSV: `table_iv.csv`; improvement = (ξ_ECMS − ξ_AECMS) / ξ_ECMS; paper: s0 = 2.6.)\n')
        if best is not None:
            md.append(f'## Table V analogue — AECMS-style ({best.key}, the λ with the lowest mean ξ) vs ECMS(s0)\n')
            md.append(md_table(TABLE_V_COLS, table_v(metrics, drivers, best.key)))
            md.append('(CSV: `table_v.csv`. Paper: SoC_f closer to 0.6, less driving-charging for moderate drivers, '
                      'mechanical braking energy −3 … −7 %.)\n')
    if dp or hindsight:
        md.append('## Benchmarks: DP optimum and hindsight-best constant EF\n')
        md.append(md_table(BENCH_COLS, bench_rows(drivers, dp, hindsight)))
        unreach = [d for d in drivers if d in dp and not dp[d]['at_soc0']['reachable']]
        md.append(f'(CSV: `benchmarks.csv`.) DP: backward DP over the driver\'s {cfg.dp_demand_source} torque demand '
                  f'(from its {_demand_variant(variants)} run; why not the pedal demand: sweep.py), regeneration '
                  f'δ = {cfg.dp_delta:g}, on the plant\'s 0.02 s step, boundary line '
                  f'{"on" if cfg.dp_boundary_line else "OFF"}. *DP min-ξ*: terminal co-state = Eq. 33\'s own '
                  'charge value, i.e. the control that minimises ξ itself (a lower bound of every strategy\'s ξ on '
                  'this trajectory). *Highest reachable SoC_f*: the DP at a co-state of '
                  f'{cfg.dp_lambda_max_ef:g} (as an EF). *DP at SoC0*: fuel optimum ending at SoC_f = SoC0, from the '
                  'DP frontier (sweep.py). Hindsight: the constant EF whose ECMS run ends at SoC_f = '
                  f'{cfg.hs_soc_target} (±{cfg.hs_tol:g}), s in [{cfg.hs_s_lo:g}, {cfg.hs_s_hi:g}], '
                  f'≤ {cfg.hs_max_runs} runs.\n')
        if unreach:
            md.append('**SoC0 is not reachable** on the demand of ' + ', '.join(
                f"{d} (highest final SoC {dp[d]['soc_max']:.4f})" for d in unreach) + ': even the DP cannot '
                'sustain the charge over this cycle for these drivers — for them there is no DP at SoC0 (gap (a)) '
                'and no hindsight constant EF reaching SoC_f = 0.6; gaps (a*) and (b) remain.\n')
    if dp:
        rows, _ = gap_rows(metrics, drivers, variants, dp, dp_eq, hindsight)
        md.append('## Gap to the DP optimum\n')
        ce = _eq33_ef()
        lam0 = [f"{d}: {dp[d]['at_soc0']['lambda_as_ef']:.3f}" if math.isfinite(dp[d]['at_soc0']['lambda_as_ef'])
                else f'{d}: ≫ 2.78 (SoC0 next to the highest reachable SoC_f)' for d in drivers
                if d in dp and dp[d]['at_soc0']['reachable']]
        lam_all = [r['dp_lambda_ef'] for r in rows if r.get('dp_lambda_ef') is not None
                   and math.isfinite(r['dp_lambda_ef']) and not r['variant'].startswith('DP')]
        md.append('(a) on ξ (Eq. 33) against the DP ending at SoC0 (only where reachable); (a*) on ξ against the '
                  'ξ-optimal DP; (b) on fuel at EQUAL final SoC: the DP held to the strategy\'s own SoC_f. Why (b): '
                  f'Eq. 33 credits charge at 1/(Q·η_e·η_m) with η_e·η_m = {1 / ce:.2f}, i.e. at an EF of '
                  f'{ce:.2f}, while the optimum\'s marginal value of charge (the DP co-state as an EF) is '
                  + (f"{', '.join(lam0)} at SoC0 and " if lam0 else '')
                  + (f'{min(lam_all):.2f} … {max(lam_all):.2f} at the strategies\' final SoCs' if lam_all else '—')
                  + ': where it is below 2.78, ξ credits a strategy that ends higher more than that charge cost the '
                  'optimum (the ξ-optimal DP over-charges for that reason), where above, ξ under-charges a deficit; '
                  'only (b) compares fuel with fuel. ' +
                  ('Equal-SoC DP for every strategy.' if cfg.equal_soc == 'all' else
                   'Equal-SoC DP for ECMS(s0) and the best AECMS-style of each driver only.') +
                  ' The equal-SoC DP fuel is F(SoC_f) on the frontier of DP solves (each solve with co-state λ is '
                  'the exact optimum at the SoC it reaches, F\' = λ), Hermite-interpolated between two solves at most '
                  f'{cfg.dp_frontier_max_gap:g} apart; ± is half the bracket between the tangents (lower bound) and '
                  'the chord (upper bound).\n')
        md.append(md_table(GAP_COLS, rows))
        n_extra = sum(dp_eq[d]['n_solves'] for d in dp_eq)
        worst = max((r['dp_bracket_g'] / r['fuel_dp_equal_soc_g'] for r in rows if r.get('dp_bracket_g') is not None
                     and r.get('fuel_dp_equal_soc_g')), default=None)
        bad = [f"{r['driver']} {r['variant']} ({r['dp_status']})" for r in rows if r.get('dp_status') and
               not r['dp_status'].startswith(('interpolated', 'on a frontier'))]
        md.append(f'(CSV: `gap_to_dp.csv`.) DP solves: {sum(dp[d]["n_solves"] for d in dp)} in all '
                  f'({n_extra} for the coverage of the strategies\' SoC_f); widest bracket ±'
                  + (f'{100 * worst:.3f} %' if worst is not None else '—') + ' of the DP fuel.'
                  + (' Not bracketed: ' + '; '.join(bad) + '.' if bad else '') + '\n')
    md.append('## Claims (PAPER_NOTES §4), computed from the runs\n')
    for c in claims:
        md.append(_claim_md(c))
    md.append('## Checks\n')
    for c in checks:
        if c['id'] == 'dp_gap':
            parts = []
            for way, name in (('fuel_equal_soc', '(b) fuel at equal SoC_f'), ('xi_min', '(a*) ξ vs DP min-ξ'),
                              ('xi', '(a) ξ vs DP at SoC0')):
                parts.append(f"{name} **{c['verdict_' + way]}** (" + ', '.join(
                    f'{d}: {_fv(v)} %' for d, v in c['gap_' + way + '_pct'].items() if v is not None) + ')')
            md.append(f"- {c['title']}: " + '; '.join(parts) + (f" — {c['reason']}" if c.get('reason') else ''))
        else:
            md.append(f"- {c['title']}: **{c['verdict']}** (" + ', '.join(f'{d}: {_fv(v)}' for d, v in
                                                                            c['values'].items()) + ')'
                      + (f" — {c['reason']}" if c.get('reason') else ''))
    md.append('')
    if fig_names:
        md.append('## Figures\n\n' + '\n'.join(f'![{n}]({n})' for n in fig_names) + '\n')
    if m3_table:
        md.append(m3_table)
    if per_run_fig_names:
        md.append('\n'.join(f'![{n}]({n})' for n in per_run_fig_names) + '\n')
    md.append('## Timing\n')
    md.append(f"Total wall {timing['total_wall_s']:.1f} s with {timing['jobs']} process(es); task CPU sum "
              f"{timing['task_cpu_s']:.1f} s (runs {timing['cpu_by_kind'].get('run', 0):.1f}, DP "
              f"{timing['cpu_by_kind'].get('dp', 0):.1f}, equal-SoC DP {timing['cpu_by_kind'].get('dp_equal', 0):.1f}, "
              f"hindsight {timing['cpu_by_kind'].get('hindsight', 0):.1f} s). The machine is shared: wall time "
              'depends on the other load.\n')
    (Path(out) / 'report.md').write_text('\n'.join(md))


def _eq33_ef():
    from .metrics import EvaluationConstants
    c = EvaluationConstants.load()
    return 1.0 / (c.eta_engine * c.eta_motor)


def _demand_variant(variants):
    keys = [v.key for v in variants]
    return 'ecms_s0' if 'ecms_s0' in keys else keys[0]


def _strip(obj):
    """JSON-ready: numpy arrays dropped, numpy scalars to Python."""
    if isinstance(obj, dict):
        return {str(k): _strip(v) for k, v in obj.items() if not isinstance(v, np.ndarray)}
    if isinstance(obj, (list, tuple)):
        return [_strip(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# ================================================================================================== main
def _parser():
    from .run import _HelpFormatter, strategies_epilog
    p = argparse.ArgumentParser(prog='hev-sweep', description=__doc__.split('\n\n')[0],
                                formatter_class=_HelpFormatter, epilog=strategies_epilog())
    p.add_argument('--config', default=None, help='sweep YAML [config/sweep.yaml]')
    p.add_argument('--drivers', default=None, help='comma-separated drivers [config]')
    p.add_argument('--strategies', default=None, help='comma-separated of ' + ', '.join(STRATEGY_TOKENS)
                   + ' or any registered strategy (listed below) [config]')
    p.add_argument('--lambdas', default=None, help='comma-separated Eq. 30 gains for aecms_style [config]')
    p.add_argument('--no-dp', action='store_true', help='skip the DP optimum')
    p.add_argument('--no-hindsight', action='store_true', help='skip the hindsight-best constant EF')
    p.add_argument('--equal-soc', choices=EQUAL_SOC_MODES, default=None,
                   help='DP at equal final SoC for all strategies / ECMS(s0) + best AECMS-style / none [config]')
    p.add_argument('--jobs', '-j', type=int, default=None, help='worker processes [min(2, CPUs)]')
    p.add_argument('--out', '-o', default=None, help='run folder [runs/sweep-<date>]')
    p.add_argument('--t-end', type=float, default=-1.0, help='stop each run after this sim time [s] (< 0: whole cycle)')
    p.add_argument('--cycle', default=None, help='cycle name or CSV path [config]')
    p.add_argument('--vehicle', default=None, help='vehicle YAML or shipped name, e.g. city_bus_12m [config: '
                   'config/vehicles/city_bus_18t.yaml]')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    return p


def _split(s):
    return [x.strip() for x in s.split(',') if x.strip()]


def _default_out():
    base = Path('runs') / f"sweep-{time.strftime('%Y%m%d')}"
    out, i = base, 2
    while out.exists() and any(out.iterdir()):
        out = base.with_name(f'{base.name}-{i}')
        i += 1
    return out


def config_from_args(args) -> SweepConfig:
    cfg = load_sweep_config(args.config)
    kw = {}
    if args.drivers:
        kw['drivers'] = tuple(_split(args.drivers))
    if args.strategies:
        kw['strategies'] = tuple(_split(args.strategies))
    if args.lambdas:
        try:
            kw['lambdas'] = tuple(float(x) for x in _split(args.lambdas))
        except ValueError:
            raise SweepConfigError('command line', '--lambdas', args.lambdas, 'comma-separated numbers')
        for x in kw['lambdas']:
            _num('command line', '--lambdas', x, 0.0, 2.0)
    if args.no_dp:
        kw['dp_enabled'] = False
    if args.no_hindsight:
        kw['hindsight_enabled'] = False
    if args.equal_soc:
        kw['equal_soc'] = args.equal_soc
    if args.cycle:
        kw['cycle'] = args.cycle
    if args.vehicle is not None:
        kw['vehicle'] = _vehicle_path(args.vehicle, Path.cwd())
    if args.t_end is not None:
        if not math.isfinite(args.t_end) or args.t_end == 0:
            raise SweepConfigError('command line', '--t-end', args.t_end,
                                   'a number of seconds > 0, or < 0 for the whole cycle')
        if args.t_end > 0:
            kw['t_end'] = float(args.t_end)
    cfg = replace(cfg, **kw)
    validate_config(cfg)
    return cfg


def run_sweep(cfg: SweepConfig, out: Path, jobs: int = 2, figures: bool = True, progress: bool = True) -> dict:
    """The whole sweep into ``out``; returns the metrics.json document."""
    from hev_plant_sim.cycle import load_cycle
    from hev_plant_sim.drivers import driver_names
    known = driver_names()
    bad = [d for d in cfg.drivers if d not in known]
    if bad:
        raise SweepConfigError('command line / config', 'drivers', bad, 'drivers of config/drivers.yaml: '
                               + ', '.join(known))
    load_cycle(cfg.cycle)              # a bad cycle fails here, not in every worker
    _preflight(cfg.vehicle)            # ... and so does every other configuration file the workers read
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # every run of the sweep reads ONE snapshot of the configuration (drivers, vehicle, style model, controller,
    # evaluation), copied into the run folder: a config file edited while the sweep runs cannot mix two versions
    # (each offline run re-reads drivers.yaml), and the folder documents what was run
    import shutil

    from hev_powertrain.paths import config_path
    snap = out / 'config'
    root = Path(config_path('evaluation.yaml')).parent
    shutil.copytree(root, snap)
    if cfg.vehicle and Path(cfg.vehicle).resolve().is_relative_to(root.resolve()):   # a shipped vehicle: its copy
        cfg = replace(cfg, vehicle=str(snap.resolve() / Path(cfg.vehicle).resolve().relative_to(root.resolve())))
    old_env = os.environ.get('HEV_CONFIG_DIR')
    os.environ['HEV_CONFIG_DIR'] = str(snap.resolve())
    try:
        return _run_sweep(cfg, out, jobs, figures, progress)
    finally:
        if old_env is None:
            os.environ.pop('HEV_CONFIG_DIR', None)
        else:
            os.environ['HEV_CONFIG_DIR'] = old_env


def _preflight(vehicle_config=''):
    """Load (and so validate) the vehicle, controller parameters, style model and evaluation constants the workers
    will use: a bad file is one ConfigError here, not a traceback in a worker after minutes of runs."""
    from hev_ecms_controller.config import load_params
    from hev_powertrain.config import load_vehicle
    from hev_style_recognizer import model_io
    from hev_style_recognizer.defaults import default_model_path

    from .metrics import EvaluationConstants
    vehicle = load_vehicle(vehicle_config or None)
    load_params()
    model_io.load(default_model_path())
    EvaluationConstants.load(vehicle=vehicle)


def _run_sweep(cfg: SweepConfig, out: Path, jobs: int, figures: bool, progress: bool) -> dict:
    from .report import comparison_table, make_figures
    from .run import dump_json
    variants = build_variants(cfg)
    if not variants:
        raise SweepConfigError('command line / config', 'strategies', list(cfg.strategies), 'at least one strategy')
    dp_opts = {'delta': cfg.dp_delta, 'boundary_line': cfg.dp_boundary_line}
    fig_driver = 'moderate-3' if 'moderate-3' in cfg.drivers else cfg.drivers[0]
    tasks = plan_tasks(cfg, variants, dp_opts, figure_driver=fig_driver)
    t0 = time.perf_counter()
    prog = Progress(len(tasks), sum(t.weight for t in tasks)) if progress else None
    done = execute(tasks, jobs, prog)
    wall = time.perf_counter() - t0
    drivers = list(cfg.drivers)
    metrics = {d: {v.key: done[('run', d, v.key)]['metrics'] for v in variants} for d in drivers}
    demand_variant = _demand_variant(variants)
    for d in drivers:         # same trajectory as the run the DP demand comes from? (max speed deviation)
        ref = done[('run', d, demand_variant)]['speed']
        for v in variants:
            sp = done[('run', d, v.key)]['speed']
            metrics[d][v.key]['traj_max_speed_dev_mps'] = float(np.max(np.abs(sp - ref))) if len(sp) == len(ref) \
                else math.inf
    groups = {d: driver_group(d, metrics[d][variants[0].key].get('truth_aggressive_share')) for d in drivers}
    dp_raw = {d: done[('dp', d)] for d in drivers if ('dp', d) in done}
    dp_eq = {d: done[('dp_equal', d)] for d in drivers if ('dp_equal', d) in done}
    dp = {d: assemble_dp(dp_raw[d], dp_eq.get(d)) for d in dp_raw}
    hindsight = {d: done[('hindsight', d)] for d in drivers if ('hindsight', d) in done}
    _, gaps = gap_rows(metrics, drivers, variants, dp, dp_eq, hindsight) if dp else ([], {})
    best = best_lambda(metrics, drivers, variants)
    fixed = next((v.key for v in variants if v.strategy == 'ecms' and v.s0 > 0), None)
    claims, checks = [], []
    style_key = best.key if best else None
    claims.append(claim1_aggressiveness(metrics, drivers, fixed) if fixed else
                  {'id': 1, 'title': 'needs ecms_fixed', 'verdict': NA})
    claims.append(claim2_moderate_charging(metrics, drivers, groups, fixed) if fixed else
                  {'id': 2, 'title': 'needs ecms_fixed', 'verdict': NA})
    for fn, i in ((claim3_style_lowers_xi, 3), (claim4_soc_towards_ref, 4), (claim5_braking_energy, 5)):
        if style_key and 'ecms_s0' in metrics[drivers[0]]:
            args = (metrics, drivers, groups, 'ecms_s0', style_key) if fn is not claim4_soc_towards_ref else \
                (metrics, drivers, 'ecms_s0', style_key)
            claims.append(fn(*args))
        else:
            claims.append({'id': i, 'title': 'needs ecms and aecms_style', 'verdict': NA})
    for v in (fixed, 'ecms_s0'):
        if v and v in metrics[drivers[0]]:
            checks.append(check_calibration(metrics, drivers, groups, v))
    if dp:
        inside = [v.key for v in variants if cfg.dp_delta >= 1.2
                  or v.strategy in ('ecms', 'aecms_soc') + _delta1_plugins(variants)]
        checks.append(check_dp_lower_bound(gaps, drivers, inside + ['hindsight_ecms']))
    if style_key and dp:
        checks.append(check_style_near_dp(gaps, drivers, style_key))
    soc_v = next((v.key for v in variants if v.strategy == 'aecms_style_soc'), None)
    if soc_v:
        checks.append(check_style_soc_end(metrics, drivers, soc_v))
    claim_reasons(claims + checks, metrics, drivers, groups, gaps, style_key, dp, hindsight, fixed)
    # ---- tables (CSV)
    if fixed:
        rows, paper = table_iii(metrics, drivers, fixed)
        write_csv(out / 'table_iii.csv', [Column('source', 'source', '{}')] + TABLE_III_COLS,
                  [dict(r, source='ours') for r in rows] + [dict(r, source='paper') for r in paper])
    if 'ecms_s0' in metrics[drivers[0]]:
        cols, rows, paper = table_iv(metrics, drivers, variants)
        if len(cols) > 2:
            write_csv(out / 'table_iv.csv', [Column('source', 'source', '{}')] + cols,
                      [dict(r, source='ours') for r in rows] + [dict(r, source='paper') for r in paper])
        if best:
            write_csv(out / 'table_v.csv', TABLE_V_COLS + [Column('style_variant', 'style', '{}')],
                      [dict(r, style_variant=best.key) for r in table_v(metrics, drivers, best.key)])
    if dp or hindsight:
        write_csv(out / 'benchmarks.csv', BENCH_COLS, bench_rows(drivers, dp, hindsight))
    if dp:
        rows, _ = gap_rows(metrics, drivers, variants, dp, dp_eq, hindsight)
        write_csv(out / 'gap_to_dp.csv', GAP_COLS, rows)
    # ---- figures
    fig_names, run_figs, m3 = [], [], ''
    pair = [k for k in ('ecms_s0', 'aecms_style_l0.15') if ('run', fig_driver, k) in done
            and 'trace' in done[('run', fig_driver, k)]]
    if figures:
        if fixed:
            three = [d for d in ('moderate-1', 'moderate-2', 'aggressive-1') if d in drivers] or drivers[:3]
            if len(three) < 3:
                three = drivers[:3]
            series = {d: done[('run', d, fixed)]['series'] for d in three}
            fig_names.append(fig_ecms_soc_fuel(out, series, three, fixed,
                                               {d: dp_raw[d]['series'] for d in three if d in dp_raw}))
        fig_names.append(fig_xi_bars(out, metrics, drivers, variants, dp, hindsight))
        if dp:
            names = [v.key for v in variants] + (['hindsight_ecms'] if hindsight else [])
            fig_names.append(fig_gaps(out, gaps, drivers, names))
        if pair:
            sub = out / f'{fig_driver}'
            sub.mkdir(exist_ok=True)
            res = []
            for k in pair:
                v = next(v for v in variants if v.key == k)
                res.append({'spec': v.spec(fig_driver, cfg), 'metrics': metrics[fig_driver][k],
                            'trace': done[('run', fig_driver, k)]['trace']})
            run_figs = [f'{fig_driver}/{n}' for n in make_figures(sub, res)]
    if pair:
        m3 = (f'## Per-run comparison, {fig_driver}: ' + ' vs '.join(pair) + '\n\n' +
              comparison_table(pair, [metrics[fig_driver][k] for k in pair]))
    # ---- timing + metrics.json
    cpu_by_kind = {}
    for k, r in done.items():
        cpu_by_kind[k[0]] = cpu_by_kind.get(k[0], 0.0) + float(r.get('timing', {}).get('cpu_s', 0.0))
    timing = {'total_wall_s': wall, 'jobs': jobs, 'task_cpu_s': sum(cpu_by_kind.values()), 'cpu_by_kind': cpu_by_kind,
              'n_tasks': len(tasks)}
    compose_report(out, cfg, variants, metrics, drivers, groups, dp, dp_eq, hindsight, claims, checks, best,
                   timing, fig_names, run_figs, m3)
    doc = {
        'config': {k: v for k, v in vars(cfg).items()},
        'variants': [vars(v) for v in variants],
        'groups': groups,
        'best_lambda_variant': style_key,
        'runs': {f'{d}/{v.key}': {'driver': d, 'variant': v.key, 'spec': vars(v.spec(d, cfg)),
                                  'metrics': metrics[d][v.key], 'timing': done[('run', d, v.key)]['timing']}
                 for d in drivers for v in variants},
        'dp': {d: _strip(r) for d, r in dp.items()},
        'dp_equal_soc': {d: _strip({k: x for k, x in r.items() if k != 'frontier'}) for d, r in dp_eq.items()},
        'hindsight': {d: _strip(r) for d, r in hindsight.items()},
        'gaps': _strip(gaps),
        'claims': _strip(claims),
        'checks': _strip(checks),
        'timing': timing,
    }
    dump_json(out / 'metrics.json', _strip(doc))
    return doc


def strip_timing(obj):
    """The document without its wall-clock parts (every key named 'timing'), for determinism checks."""
    if isinstance(obj, dict):
        return {k: strip_timing(v) for k, v in obj.items() if k != 'timing'}
    if isinstance(obj, list):
        return [strip_timing(v) for v in obj]
    return obj


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ConfigError as exc:
        print(f'hev-sweep: {exc}', file=sys.stderr)
        return 2
    jobs = args.jobs if args.jobs is not None else min(2, os.cpu_count() or 1)
    if jobs < 1:
        print(f"hev-sweep: key '--jobs': got {jobs}, expected an integer >= 1", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else _default_out()
    if args.out and out.exists() and any(out.iterdir()):
        print(f'hev-sweep: output folder {out} exists and is not empty; choose another with --out', file=sys.stderr)
        return 2
    n_runs = len(cfg.drivers) * len(build_variants(cfg))
    print(f'hev-sweep: {len(cfg.drivers)} driver(s) x {len(build_variants(cfg))} strategy variant(s) = {n_runs} runs'
          f"{', DP' if cfg.dp_enabled else ''}{', hindsight EF' if cfg.hindsight_enabled else ''}; {jobs} process(es)"
          f' -> {out}', file=sys.stderr)
    try:
        doc = run_sweep(cfg, out, jobs=jobs, figures=not args.no_figures)
    except ConfigError as exc:
        print(f'hev-sweep: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('\nhev-sweep: interrupted', file=sys.stderr)
        return 130
    t = doc['timing']
    print(f"hev-sweep: done in {t['total_wall_s']:.1f} s (task CPU {t['task_cpu_s']:.1f} s) -> {out}/report.md")
    for c in doc['claims'] + doc['checks']:
        print(f"  {c['id']}: {c['verdict']}  {c['title']}")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
