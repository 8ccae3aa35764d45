"""The cycle library: every shipped cycle loads and has its provenance; ``hev-cycle list`` and ``hev-cycle import``."""
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hev_plant_sim.cycle import KMH, load_cycle, read_cycle_csv
from hev_plant_sim.cycle_tool import (cycle_stats, main, read_log, resample, shipped_cycles, stats_table)

ROOT = Path(__file__).resolve().parents[2]
CYCLES = ROOT / 'config' / 'cycles'
PROV = (CYCLES / 'PROVENANCE.md').read_text()
HEV_CYCLE = str(Path(sys.executable).parent / 'hev-cycle')
BUS_CYCLES = {'ccbc', 'arterial', 'busrte', 'cbd_bus', 'commuter', 'cshvr', 'manhattan_bus', 'new_york_bus',
              'nuremberg_r36_bus', 'wvu_city', 'wvu_inter', 'wvu_sub'}


def test_every_shipped_cycle_loads_and_has_its_provenance():
    names = shipped_cycles()
    assert set(names) == BUS_CYCLES
    for n in names:
        c = load_cycle(n)
        assert c.duration > 200 and c.total_distance > 900 and c.speed[-1] == 0.0, n
        data = (CYCLES / f'{n}.csv').read_bytes()
        row = re.search(rf'^\| `{n}\.csv` \| (.+) \| `([0-9a-f]{{16}})` \|$', PROV, re.M)
        assert row, f'{n}.csv has no row in config/cycles/PROVENANCE.md'
        assert hashlib.sha256(data).hexdigest()[:16] == row.group(2), f'{n}.csv changed: update its provenance'
        if data.startswith(b'# source: ADVISOR'):
            assert 'ADVISOR' in row.group(1)
    notice = (CYCLES / 'LICENSE-ADVISOR.txt').read_text()
    assert 'Permission is hereby granted' in notice and 'Alliance for Sustainable Energy' in notice
    assert 'LICENSE-ADVISOR.txt' in PROV


def test_figures_in_the_provenance_are_the_commands_output():
    table = stats_table([cycle_stats(load_cycle(n)) for n in shipped_cycles()])
    assert table in PROV, 'config/cycles/PROVENANCE.md figures differ from `hev-cycle list`; paste its output'


def test_ccbc_figures_match_its_standard():
    s = cycle_stats(load_cycle('ccbc'))
    assert s['distance_km'] == pytest.approx(5.898, abs=1e-3)     # GB/T 19754: 5.898 km
    assert s['max_kmh'] == pytest.approx(60.0)
    assert s['stops'] == 14                                       # 14 micro-trips
    assert s['duration_s'] == 1313.0
    assert 0.9 < s['max_accel_mps2'] < 0.92 and -1.05 < s['max_decel_mps2'] < -1.03


def test_stops_count_a_jittering_queue_once():
    t = np.arange(12.0)
    v = np.array([0, 5, 5, 0.02, 0.3, 0.05, 0.2, 0.0, 5, 5, 0.0, 0.0])      # m/s
    from hev_plant_sim.cycle import Cycle
    assert cycle_stats(Cycle(t, v))['stops'] == 2


def run(*args):
    return subprocess.run([HEV_CYCLE, *map(str, args)], capture_output=True, text=True, timeout=120)


def one_line_error(r, *needles):
    assert r.returncode == 2, r.stdout + r.stderr
    assert 'Traceback' not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for n in needles:
        assert n in r.stderr, (n, r.stderr)


@pytest.mark.process          # runs hev-cycle
def test_list_command():
    r = run('list')
    assert r.returncode == 0, r.stderr
    for n in BUS_CYCLES:
        assert re.search(rf'^\| {n} \| \d+ \| \d+\.\d{{3}} \|', r.stdout, re.M), n
    r = run('list', '--json', 'ccbc', CYCLES / 'wvu_city.csv')
    rows = json.loads(r.stdout)
    assert [x['name'] for x in rows] == ['ccbc', 'wvu_city'] and rows[0]['stops'] == 14
    one_line_error(run('list', 'no_such_cycle'), "no such shipped cycle")


def write(tmp_path, text, name='log.csv'):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.process          # runs hev-cycle
def test_import_detects_delimiter_columns_units_and_keeps_the_distance(tmp_path):
    # semicolons, decimal commas, a comment, extra columns, time in ms, speed in mph, a start at 5 s
    rows = ['# logged by a data logger', 'Zeit;Time [ms];Speed (mph);Throttle']
    t = np.arange(5000, 65001, 500)                     # 0.5 s steps, 60 s
    v = 20 * np.sin(np.pi * (t - 5000) / 60000.0)       # mph, 0 at both ends
    for k, (ti, vi) in enumerate(zip(t, v)):
        rows.append(f'x{k};{ti};{vi:.4f}'.replace('.', ',') + ';0,3')
    p = write(tmp_path, '\n'.join(rows) + '\n')
    out = tmp_path / 'mine.csv'
    r = run('import', p, '-o', out, '--time-col', 'Time [ms]')
    assert r.returncode == 0, r.stderr
    assert 'wrote' in r.stdout
    c = load_cycle(str(out))                             # the plant's loader reads it
    assert c.time[1] - c.time[0] == pytest.approx(0.02) and np.allclose(np.diff(c.time), 0.02)
    assert c.duration == pytest.approx(60.0) and c.t_start_s == 0.0
    exact = 20 * 1609.344 / 3600 * 60 * 2 / np.pi        # integral of the sine [m]
    assert c.total_distance == pytest.approx(exact, rel=2e-3)
    assert c.speed.max() / KMH == pytest.approx(20 * 1.609344, rel=1e-3)
    head = out.read_text().splitlines()[:3]
    assert head[0].startswith("# imported by hev-cycle from log.csv: time column 'Time [ms]' (ms), speed column "
                              "'Speed (mph)' (mph)") and head[2] == 'time_s,speed_kmh'


def test_import_averages_a_noisy_high_rate_log(tmp_path):
    rng = np.random.default_rng(7)
    t = np.arange(0, 120.0001, 0.01)                    # 100 Hz
    truth = np.clip(10 * np.sin(np.pi * t / 120), 0, None)
    v = np.abs(truth + rng.normal(0, 0.5, t.size))      # m/s, noisy, never negative
    p = write(tmp_path, 'time_s,speed_m_s\n' + ''.join(f'{a:.2f},{b:.4f}\n' for a, b in zip(t, v)))
    tk, vk, src = resample(*read_log(p)[:2], dt=1.0)
    assert np.allclose(np.diff(tk), 1.0) and tk[-1] == pytest.approx(120.0)
    assert np.abs(vk - np.interp(tk, t, truth))[1:-1].max() < 0.3     # the noise averaged over each 1 s cell
    assert vk.sum() * 1.0 == pytest.approx(src.total_distance, rel=5e-3)


@pytest.mark.process          # runs hev-cycle
def test_import_without_header_needs_columns_and_units(tmp_path):
    p = write(tmp_path, '0 0\n1 3.6\n2 7.2\n3 0\n')
    one_line_error(run('import', p, '-o', tmp_path / 'a.csv'), 'no header row', '--time-col')
    one_line_error(run('import', p, '-o', tmp_path / 'a.csv', '--time-col', '1', '--speed-col', '2'),
                   'cannot tell the unit of the time column', '--time-unit')
    r = run('import', p, '-o', tmp_path / 'a.csv', '--time-col', '1', '--speed-col', '2', '--time-unit', 's',
            '--speed-unit', 'kmh', '--dt', '0.5')
    assert r.returncode == 0, r.stderr
    c = read_cycle_csv(tmp_path / 'a.csv')
    assert c.n_samples == 7 and c.total_distance == pytest.approx(3.0, rel=0.02)   # 0.5 + 1.5 + 1 m
    # an existing output is not overwritten without --force
    one_line_error(run('import', p, '-o', tmp_path / 'a.csv', '--time-col', '1', '--speed-col', '2',
                       '--time-unit', 's', '--speed-unit', 'kmh'), 'exists', '--force')


@pytest.mark.parametrize('text, needles', [
    ('time_s,speed_kmh\n0,0\n1,5\n1,6\n2,0\n', ['log.csv:4', 'does not increase']),
    ('time_s,speed_kmh\n0,0\n2,5\n1,6\n', ['log.csv:4', 'does not increase']),
    ('time_s,speed_kmh\n0,0\n1,-0.5\n2,0\n', ['log.csv:3', 'negative speed -0.5 kmh']),
    ('time_s,speed_kmh\n0,0\n1,5\n30,5\n31,0\n', ['log.csv:4', 'gap of 29 s', '--max-gap']),
    ('time_s,speed_kmh\n0,0\n1,\n2,0\n', ['log.csv:3', 'missing speed']),
    ('time_s,speed_kmh\n0,0\n1,fast\n', ['log.csv:3', "speed 'fast' is not a number"]),
    ('time_s,speed_kmh\n0,0\n1,nan\n', ['log.csv:3', 'not finite']),
    ('time_s,speed\n0,0\n1,5\n', ["cannot tell the unit of the speed column 'speed'", '--speed-unit']),
    ('time_s,speed_kmh,velocity_mps\n0,0,0\n1,5,1\n', ['several columns', '--speed-col']),
    ('time_s,speed_mps\n0,0\n1,90\n', ['log.csv:3', 'above 200 km/h']),
    ('# nothing\n', ['no data']),
])
@pytest.mark.process          # runs hev-cycle
def test_import_errors_are_one_line(tmp_path, text, needles):
    p = write(tmp_path, text)
    one_line_error(run('import', p, '-o', tmp_path / 'out.csv'), *needles)
    assert not (tmp_path / 'out.csv').exists()


def test_gap_limit_is_an_option_and_shipped_cycles_round_trip(tmp_path):
    p = write(tmp_path, 'time_s,speed_kmh\n0,0\n1,5\n30,5\n31,0\n')
    assert main(['import', str(p), '-o', str(tmp_path / 'g.csv'), '--max-gap', '40', '--dt', '1']) == 0
    # a shipped cycle (the project's own format, a start at 1 s) imported onto the plant step: same distance
    out = tmp_path / 'wvu.csv'
    assert main(['import', str(CYCLES / 'wvu_city.csv'), '-o', str(out)]) == 0
    a, b = load_cycle('wvu_city'), load_cycle(str(out))
    assert b.total_distance == pytest.approx(a.total_distance, rel=1e-4)
    assert b.duration == pytest.approx(a.duration, abs=0.02)
    tt = np.linspace(1, a.duration - 1, 500)
    assert np.abs(b.speed_at(tt) - a.speed_at(tt)).max() < 0.05
