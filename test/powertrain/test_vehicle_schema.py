"""docs/vehicle_schema.md is generated from the validator and stays so; the second shipped vehicle (city_bus_12m)."""
import filecmp
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hev_powertrain import calibration, schema_doc
from hev_powertrain.config import load_vehicle
from hev_powertrain.paths import config_path

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.process
def test_doc_is_the_generators_output():
    doc = (ROOT / 'docs' / 'vehicle_schema.md').read_text(encoding='utf-8')
    assert doc == schema_doc.render_markdown(), \
        'docs/vehicle_schema.md is stale: python -m hev_powertrain.schema_doc -o docs/vehicle_schema.md'
    assert subprocess.run([sys.executable, '-m', 'hev_powertrain.schema_doc', '--check'], timeout=120).returncode == 0


def test_every_key_the_validator_reads_is_documented_and_nothing_else():
    traced = {r['key'] for r in schema_doc.collect()['rows']}
    missing = traced - set(schema_doc.MEANINGS)
    assert not missing, f'keys read by hev_powertrain/config.py without a meaning in schema_doc.MEANINGS: {missing}'
    sections = {k.split('.')[0] for k in traced} | {'schema_version'}     # sections and the version: by hand
    stale = set(schema_doc.MEANINGS) - traced - sections
    assert not stale, f'schema_doc.MEANINGS documents keys the validator no longer reads: {stale}'
    # keys config.py names in its checks (read statically), e.g. a new optional key no shipped file uses yet
    unseen = schema_doc.validator_keys() - traced
    assert not unseen, (f'config.py checks {unseen}, which no shipped vehicle (nor the fuel_map variant) exercises: '
                        'use it in a shipped vehicle or add a variant to schema_doc, and give it a meaning')
    assert {'body.mass', 'engine.bsfc_map', 'engine.fuel_map', 'battery.r_charge',
            'shift_schedule.upshift_speed.lines.<g>'} <= traced


def test_the_ast_reader_sees_keys_the_way_config_py_writes_them():
    src = '''
def _build_x(c, d):
    b = 'battery'
    c.quantity(d, f'{b}.foo', 'V', 0, 1)
    for k, unit in (('p', 'V'), ('q', 'A')):
        c.curve(d, f'{b}.{k}', '1', unit)
    if 'opt' in d:
        c.integer(d, 'body.opt', 0, 3)
'''
    assert schema_doc.validator_keys(src) == {'battery.foo', 'battery.p', 'battery.q', 'body.opt'}


def test_recorded_ranges_are_the_validators():
    rows = {r['key']: r for r in schema_doc.collect()['rows']}
    assert rows['engine.idle_speed']['range'] == '(100, 5000]' and rows['engine.idle_speed']['unit'] == 'rpm'
    assert rows['battery.soc_min']['range'] == '[0, 1]'
    assert rows['motor.efficiency_map']['unit'] == 'rpm × N*m → 1'


# ------------------------------------------------------------------------------------------------ city_bus_12m
@pytest.fixture(scope='module')
def buses():
    return load_vehicle(), load_vehicle(config_path('vehicles/city_bus_12m.yaml'))


def test_second_vehicle_is_the_lighter_milder_bus(buses):
    big, small = buses
    assert small.name == 'city_bus_12m' and small.mass_kg == 14000.0
    assert small.motor.t_max_motoring(500.0) == pytest.approx(450.0)
    assert small.motor.p_peak_w == 90e3 and big.motor.p_peak_w == 150e3
    assert small.battery.capacity_ah == 40.0 and big.battery.capacity_ah == 70.0
    # same cells: same OCV, resistance x 70/40, so the same C-rate gives the same voltage drop
    for soc in (0.3, 0.6, 0.9):
        assert small.battery.ocv_s(soc) == pytest.approx(big.battery.ocv_s(soc))
    # the pack can feed the motor's electrical peak (90 kW / ~0.9) at mid SoC
    assert small.battery.p_max_discharge(0.6) > 90e3 / 0.9
    # same engine and gearbox
    assert small.engine.t_max(1400.0) == big.engine.t_max(1400.0)
    assert small.driveline.gear_ratios == big.driveline.gear_ratios
    from hev_ecms_controller.strategies import derive_s0
    s0, _ = derive_s0(small, small.engine.fuel_lhv_j_per_g)
    assert 2.4 < s0 < 2.7


def test_second_vehicle_tables_are_regenerable(tmp_path):
    src = Path(config_path('vehicles'))
    shutil.copy(src / 'city_bus_12m.yaml', tmp_path)
    written = calibration.write_default_maps(tmp_path / 'city_bus_12m.yaml')
    assert {p.name for p in written} == {'city_bus_12m_engine_bsfc.csv', 'city_bus_12m_engine_noload.csv',
                                         'city_bus_12m_motor_eff.csv'}
    for p in written:
        assert filecmp.cmp(p, src / p.name, shallow=False), p.name


def test_second_vehicle_drives_the_offline_path(buses):
    from hev_experiments.offline import RunSpec, run_offline
    big, small = buses
    spec = RunSpec(driver='moderate-3', strategy='ecms', cycle='ccbc', t_end=200.0,
                   vehicle_config=str(config_path('vehicles/city_bus_12m.yaml')))
    a = run_offline(spec, vehicle=small)
    assert a.summary['t_s'] == pytest.approx(200.0)
    b = run_offline(RunSpec(driver='moderate-3', strategy='ecms', cycle='ccbc', t_end=200.0), vehicle=big)
    assert a.summary['distance_m'] == pytest.approx(b.summary['distance_m'], rel=0.01)   # same driving
    assert a.summary['fuel_g'] != b.summary['fuel_g']
