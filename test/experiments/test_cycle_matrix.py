"""Every shipped driver completes every shipped bus cycle under every built-in strategy (offline path).

"Completes": the run reaches the end of the cycle without a plant error (``run_offline`` raises, e.g. a
BatteryLimitError when the SoC leaves the battery window), the SoC stays inside the battery's window
[soc_min, soc_max] at every step, and the bus has driven the cycle: at the end it is within ``END_GAP_M`` of the
lead vehicle's final position (the driver catches up at the final stop; a driver who could not keep up with the
cycle would end short of it) and it never ran into the lead vehicle.

432 runs (9 drivers × 12 cycles × 4 strategies, ~13 000 s of cycles each driver-strategy pair): ~45 min of CPU,
so the runs go to a process pool over every core, longest first, with the vehicle, style model and cycles loaded
once per worker. Marked ``slow``: deselect with ``-m "not slow"``.
"""
import math
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import pytest

from hev_ecms_controller.registry import BUILTIN

#: the bus must end within 25 m of the cycle's end: the driver stops behind the lead vehicle at its standstill
#: gap (IDM s0 + the bus length is not modelled: positions are of the front), ~2-5 m in the shipped drivers;
#: 25 m is well under one bus stop's spacing and far below the shortfall of a driver who fell behind the cycle
END_GAP_M = 25.0
_RES = {}


def _resources(cycle):
    if not _RES:
        from hev_powertrain.config import load_vehicle
        from hev_style_recognizer import model_io
        from hev_style_recognizer.defaults import default_model_path
        _RES['vehicle'] = load_vehicle()
        _RES['model'] = model_io.load(default_model_path())
    if cycle not in _RES:
        from hev_plant_sim.cycle import load_cycle
        _RES[cycle] = load_cycle(cycle)
    return _RES['vehicle'], _RES['model'], _RES[cycle]


def one_run(driver, cycle, strategy):
    """(driver, cycle, strategy, result dict): 'error' (the plant's or any exception's message) or the figures."""
    from hev_experiments.offline import RunSpec, run_offline
    vehicle, model, cyc = _resources(cycle)
    try:
        r = run_offline(RunSpec(driver=driver, strategy=strategy, cycle=cycle), vehicle=vehicle, model=model,
                        cycle=cyc)
    except Exception as exc:       # noqa: BLE001 -- reported per cell, with its message
        return driver, cycle, strategy, {'error': f'{type(exc).__name__}: {" ".join(str(exc).split())}'}
    s, soc = r.summary, r.trace['soc']
    return driver, cycle, strategy, {
        't_s': s['t_s'], 'duration_s': cyc.duration, 'soc_min': float(soc.min()), 'soc_max': float(soc.max()),
        'soc_final': s['soc'], 'end_gap_m': s['cycle_distance_m'] - s['distance_m'], 'collisions': 0
        if s['min_gap_m'] > 0 else 1, 'min_gap_m': s['min_gap_m'], 'fuel_g': s['fuel_g'],
        'window': (vehicle.battery.soc_min, vehicle.battery.soc_max)}


def problems(res):
    """Why a cell does not complete ('' when it does)."""
    if 'error' in res:
        return res['error']
    out = []
    if res['t_s'] < res['duration_s'] - 1e-6:
        out.append(f"ended at {res['t_s']:.2f} s of {res['duration_s']:.0f} s")
    lo, hi = res['window']
    if not (lo <= res['soc_min'] and res['soc_max'] <= hi):
        out.append(f"SoC {res['soc_min']:.4f}..{res['soc_max']:.4f} outside [{lo:g}, {hi:g}]")
    if abs(res['end_gap_m']) > END_GAP_M:
        out.append(f"ended {res['end_gap_m']:.1f} m short of the cycle's end")
    if res['min_gap_m'] <= 0:
        out.append(f"ran into the lead vehicle (gap {res['min_gap_m']:.2f} m)")
    return '; '.join(out)


def run_matrix(drivers, cycles, strategies, workers=None):
    from hev_plant_sim.cycle import load_cycle
    length = {c: load_cycle(c).duration for c in cycles}
    cells = sorted(((d, c, s) for d in drivers for c in cycles for s in strategies), key=lambda x: -length[x[1]])
    workers = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(workers, mp_context=get_context('spawn')) as pool:
        futs = [pool.submit(one_run, *cell) for cell in cells]
        return {(d, c, s): r for d, c, s, r in (f.result() for f in futs)}


@pytest.mark.slow
@pytest.mark.timeout(14400)      # the hang guard: ~45 min of CPU, several times that on a loaded machine
def test_every_driver_completes_every_bus_cycle_under_every_builtin_strategy():
    from hev_plant_sim.cycle_tool import shipped_cycles
    from hev_plant_sim.drivers import driver_names
    drivers, cycles = driver_names(), shipped_cycles()
    assert len(drivers) >= 9 and len(cycles) >= 12
    results = run_matrix(drivers, cycles, BUILTIN)
    assert len(results) == len(drivers) * len(cycles) * len(BUILTIN)
    if os.environ.get('HEV_MATRIX_REPORT'):           # every cell's figures, for a report (optional)
        import json
        with open(os.environ['HEV_MATRIX_REPORT'], 'w') as fh:
            json.dump([dict(driver=d, cycle=c, strategy=s, **r) for (d, c, s), r in sorted(results.items())], fh,
                      indent=1)
    failed = {k: problems(r) for k, r in results.items() if problems(r)}
    worst = max(results.values(), key=lambda r: abs(r.get('end_gap_m', math.inf)))
    assert not failed, f'{len(failed)} of {len(results)} runs do not complete:\n' + '\n'.join(
        f'  {d} on {c} under {s}: {why}' for (d, c, s), why in sorted(failed.items()))
    assert abs(worst['end_gap_m']) <= END_GAP_M
