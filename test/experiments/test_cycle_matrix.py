"""Every shipped driver completes every shipped bus cycle under every built-in strategy (offline path).

"Completes" (issue 17): the run reaches the end of the cycle without a plant error (``run_offline`` raises, e.g.
a BatteryLimitError when the SoC leaves the battery window) and the SoC stays inside the battery's window
[soc_min, soc_max] at every step. Every run must.

Also checked, strictly: that the bus *drove* the cycle — at the end it is within ``END_GAP_M`` of the lead
vehicle's final position (the driver catches up at the final stop) and it never ran into the lead vehicle. Ten
driver x cycle pairs do not, nine under every strategy alike (same pedals, same trajectory), one only under
AECMS-style (at full throttle the trajectory depends on what the battery may still give), because of the driver
model (issue 18 reworks it): they are listed in ``KNOWN_DRIVER_LIMITS`` with the measured reason, and the test
asserts that exactly these fail that check — a new failure fails the test, and so does a listed pair that starts
passing (then remove it from the list).

``--matrix full``: 432 runs (9 drivers x 12 cycles x 4 strategies, ~13 000 s of cycles per driver-strategy pair),
~45 min of CPU (measured: 2 h 10 min wall on 2 cores shared with four other sessions, load 9-12) -- too long for
every CI run, so the default ``--matrix quick`` runs 33 cells that cover every driver and every cycle (see
``matrix_cells``). The runs go to a process pool over every core, longest first, with the vehicle, style model and
cycles loaded once per worker. Marked ``slow``: deselect with ``-m "not slow"``.
"""
import os

import pytest

from hev_ecms_controller.registry import BUILTIN
from hev_experiments.tracking import STATED_LAG_M, one_run, run_cells, tracking_markdown  # noqa: F401

#: the bus must end within 25 m of the cycle's end: the driver stops behind the lead vehicle at its standstill
#: gap (IDM s0 + the bus length is not modelled: positions are of the front), ~2-5 m in the shipped drivers;
#: 25 m is well under one bus stop's spacing and far below the shortfall of a driver who fell behind the cycle
END_GAP_M = 25.0
TRACKING_TABLE = os.path.join(os.path.dirname(__file__), '..', '..', 'results', 'driver_tracking.md')


#: (driver, cycle) pairs whose bus does not drive the whole cycle, measured on the calibrated default bus and drivers
#: (ecms; identical under every strategy; the end and collision gaps measured there, the lags on the way quoted from
#: the runs before the calibration):
#: the moderate style's 80 km/h desired speed and 0.5 m/s^2 / half-throttle caps (config/drivers.yaml, tuned to
#: the CCBC's 60 km/h and +0.91 m/s^2) cannot follow the commuter cycle's 88 km/h cruise nor the arterial cycle's
#: 64 km/h legs with +1.07 m/s^2 launches; the lead vehicle pulls away and the bus is still catching up when the
#: cycle ends (mixed drivers then speed to 108-115 km/h in their aggressive episodes, and one runs into the lead
#: vehicle as it brakes at the end). Issue 18 reworks the driver model.
KNOWN_DRIVER_LIMITS = {
    ('train-moderate-a', 'commuter'): 'short',    # 622 m short: pure moderate, top speed 80 km/h < 88.5
    ('train-moderate-b', 'commuter'): 'short',    # 628 m short: same
    ('moderate-1', 'commuter'): 'short',          # 363 m short: mostly moderate (lag 1.08 km at t = 269 s)
    ('aggressive-1', 'commuter'): 'collision',    # catches up at 108 km/h, gap -8.0 m when the lead brakes
    ('train-moderate-a', 'arterial'): 'short',    # 35 m short: the lead stops at the end, the bus still coming
    ('train-moderate-b', 'arterial'): 'short',    # 40 m short
    ('moderate-3', 'arterial'): 'short',          # 69 m short (lag 226 m at t = 66 s)
    ('aggressive-1', 'arterial'): 'short',        # 133 m short: its moderate episodes fall behind (lag 281 m)
    # since the calibrated drivers (config/drivers.yaml: aggressive oscillation_decel 0.72 m/s^2, was 0.8): at
    # t = 682 s it closes on the lead at 13.9 m/s, 19 m behind, as the lead brakes from 8.4 m/s to a stop in 5 s;
    # it brakes at 0.6-0.74 pedal from 683 s, too late: gap -9.5 m at the stop (all four strategies alike)
    ('aggressive-1', 'wvu_city'): 'collision',
    # full throttle at 28 m/s (t = 814 s) with the SoC near the ECMS's lower margin (0.3 + 0.02): the ECMS holds the
    # motor back from 813.82 s (SoC 0.3200), AECMS-style (SoC 0.3245, its EF followed the style) still assists at
    # 650 N·m, so the bus is faster when it closes on the lead vehicle and the driver brakes too late: gap -2.05 m.
    # The trajectory at full throttle depends on what the battery may still give, so this limit is per strategy.
    ('aggressive-1', 'wvu_inter'): ('collision', {'aecms_style'}),
}


def incomplete(res):
    """Why a cell does not complete in the issue's sense ('' when it does): a plant error, or not to the end of the
    cycle, or the SoC outside the window."""
    if 'error' in res:
        return res['error']
    out = []
    if res['t_s'] < res['duration_s'] - 1e-6:
        out.append(f"ended at {res['t_s']:.2f} s of {res['duration_s']:.0f} s")
    lo, hi = res['window']
    if not (lo <= res['soc_min'] and res['soc_max'] <= hi):
        out.append(f"SoC {res['soc_min']:.4f}..{res['soc_max']:.4f} outside [{lo:g}, {hi:g}]")
    return '; '.join(out)


def did_not_drive_the_cycle(res):
    """'collision' / 'lag' / 'short' / '' (drove it): no collision, never further behind the lead than the stated
    lag, and at the end within END_GAP_M of the cycle's end."""
    if res['min_gap_m'] <= 0:
        return 'collision'
    if res['max_gap_m'] > STATED_LAG_M:
        return 'lag'
    return 'short' if abs(res['end_gap_m']) > END_GAP_M else ''


def check_matrix(results):
    """The assertions of the test on a {(driver, cycle, strategy): result} dict (also usable on a saved report)."""
    failed = {k: incomplete(r) for k, r in results.items() if incomplete(r)}
    assert not failed, f'{len(failed)} of {len(results)} runs do not complete:\n' + '\n'.join(
        f'  {d} on {c} under {s}: {why}' for (d, c, s), why in sorted(failed.items()))
    limits = {}
    for (d, c, s), r in results.items():
        why = did_not_drive_the_cycle(r)
        if why:
            limits.setdefault((d, c), set()).add((why, s))
    got = {k: {w for w, _ in v} for k, v in limits.items()}
    ran = {}                                          # the strategies each pair ran under
    for d, c, s in results:
        ran.setdefault((d, c), set()).add(s)
    want, where = {}, {}                              # the known limits of the cells this matrix ran
    for k, w in KNOWN_DRIVER_LIMITS.items():
        why, only = (w, None) if isinstance(w, str) else w
        under = ran.get(k, set()) if only is None else ran.get(k, set()) & only
        if under:
            want[k], where[k] = {why}, under

    def gaps(d, c):
        r = next(r for (dd, cc, _), r in sorted(results.items()) if (dd, cc) == (d, c))
        return f"end gap {r['end_gap_m']:.1f} m, min gap {r['min_gap_m']:.2f} m"
    detail = '\n'.join(f'  {d} on {c}: {sorted(v)} ({gaps(d, c)})' for (d, c), v in sorted(got.items()))
    assert got == want, f'the pairs that do not drive the whole cycle changed (KNOWN_DRIVER_LIMITS):\n{detail}'
    for k, v in limits.items():        # a driver-model limit shows under every strategy alike unless listed per strategy
        assert {s for _, s in v} == where[k], (k, v, where[k])


def run_cells(cells, workers=None):
    """Run the cells in a process pool over every core, longest cycle first."""
    from hev_plant_sim.cycle import load_cycle
    length = {c: load_cycle(c).duration for c in {c for _, c, _ in cells}}
    cells = sorted(cells, key=lambda x: -length[x[1]])
    workers = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(workers, mp_context=get_context('spawn')) as pool:
        futs = [pool.submit(one_run, *cell) for cell in cells]
        return {(d, c, s): r for d, c, s, r in (f.result() for f in futs)}


def matrix_cells(which, drivers, cycles, strategies):
    """The (driver, cycle, strategy) cells of the ``--matrix`` choice: ``full`` = every one (432 runs, ~45 min of
    CPU); ``quick`` (the default, ~4 min of CPU) = every driver on the CCBC under ECMS, and the whole cycle library
    under ECMS for a mostly moderate driver and under AECMS-style for the most aggressive one (whose episodes of
    both styles hit most of the known limits)."""
    if which == 'full':
        return [(d, c, s) for d in drivers for c in cycles for s in strategies]
    cells = [(d, c, 'ecms') for d in drivers for c in cycles]
    cells += [('aggressive-1', c, 'aecms_style') for c in cycles]
    return cells


@pytest.mark.slow
@pytest.mark.timeout(14400)      # the hang guard: ~45 min of CPU for --matrix full, several times that when loaded
def test_every_driver_completes_every_bus_cycle(request):
    """The driver x cycle x strategy matrix (``--matrix quick|full``; ``--matrix-report FILE`` writes every cell)."""
    from hev_plant_sim.cycle_tool import shipped_cycles
    from hev_plant_sim.drivers import driver_names
    drivers, cycles = driver_names(), shipped_cycles()
    assert len(drivers) >= 9 and len(cycles) >= 12
    cells = matrix_cells(request.config.getoption('--matrix'), drivers, cycles, BUILTIN)
    results = run_cells(cells)
    assert len(results) == len(cells)
    report = request.config.getoption('--matrix-report')
    if report:                                   # every cell's figures, for a report (optional)
        import json
        with open(report, 'w') as fh:
            json.dump([dict(driver=d, cycle=c, strategy=s, **r) for (d, c, s), r in sorted(results.items())], fh,
                      indent=1)
    check_matrix(results)
    # the docs' tracking table (results/driver_tracking.md, hev-driver-tracking) is this matrix's ecms cells
    ecms = {k: r for k, r in results.items() if k[2] == 'ecms'}
    if len(ecms) == len(drivers) * len(cycles):
        with open(TRACKING_TABLE) as fh:
            assert fh.read() == tracking_markdown(results), (
                'results/driver_tracking.md is stale: hev-driver-tracking --markdown results/driver_tracking.md')


def test_the_matrix_check_itself():
    """check_matrix on synthetic results (cheap): the known limits pass, anything else fails."""
    ok = {'t_s': 100.0, 'duration_s': 100.0, 'soc_min': 0.5, 'soc_max': 0.6, 'window': (0.3, 0.9),
          'end_gap_m': 2.0, 'min_gap_m': 2.5, 'max_gap_m': 120.0}
    pairs = set(KNOWN_DRIVER_LIMITS) | {('moderate-2', 'ccbc')}
    res = {}
    for d, c in pairs:
        for s in BUILTIN:
            why = KNOWN_DRIVER_LIMITS.get((d, c))
            if why is not None and not isinstance(why, str):
                why = why[0] if s in why[1] else None
            res[(d, c, s)] = dict(ok, end_gap_m=300.0 if why == 'short' else 2.0,
                                  min_gap_m=-1.0 if why == 'collision' else 2.5)
    check_matrix(res)
    for bad, msg in ((dict(ok, soc_min=0.29), 'outside'), (dict(ok, t_s=50.0), 'ended at'),
                     ({'error': 'BatteryLimitError: SoC left the window'}, 'BatteryLimitError'),
                     (dict(ok, end_gap_m=40.0), 'changed'), (dict(ok, min_gap_m=0.0), 'changed'),
                     (dict(ok, max_gap_m=STATED_LAG_M + 1.0), 'changed')):
        with pytest.raises(AssertionError, match=msg):
            check_matrix({**res, ('moderate-2', 'ccbc', 'ecms'): bad})
    fixed = {**res, **{('moderate-3', 'arterial', s): ok for s in BUILTIN}}      # a listed pair that now passes
    with pytest.raises(AssertionError, match='changed'):
        check_matrix(fixed)
