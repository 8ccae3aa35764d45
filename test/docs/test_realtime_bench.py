"""Issue 28: docs/performance.md's realtime tables are benchmarks/bench_realtime.py's output, not typed by hand: the
generated block is benchmarks/realtime_results.md, which is the benchmark's rendering of its own
benchmarks/realtime_results.json (the raw figures of the run)."""
import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location('bench_realtime', ROOT / 'benchmarks' / 'bench_realtime.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_docs_block_is_the_benchmarks_rendering_of_its_results():
    b = _bench()
    res = json.loads(b.RESULTS_JSON.read_text())
    md = b.RESULTS_MD.read_text()
    assert md == b.render(res), 'benchmarks/realtime_results.md is not the rendering of realtime_results.json'
    doc = (ROOT / 'docs' / 'performance.md').read_text()
    assert doc.count(b.BEGIN) == 1 and doc.count(b.END) == 1
    block = doc.split(b.BEGIN, 1)[1].split(b.END, 1)[0]
    assert block == '\n' + md, 'docs/performance.md: the generated block differs from benchmarks/realtime_results.md'


def test_the_results_hold_the_issues_table_and_the_tail():
    res = json.loads(_bench().RESULTS_JSON.read_text())
    rows = res['table']['rows']
    assert sorted(r['hogs'] for r in rows if not r['in_process'] and not r.get('fifo')) == [0, 4, 8]
    assert [r['hogs'] for r in rows if r['in_process']] == [8]
    for r in rows:
        assert r['steps'] == r['on_time'] + r['late'] + r['safe'] == int(round(r['duration_s'] / 0.02))
        assert 'load_1min' in r and r['audit']['steps'] == r['steps']
        assert r['in_process'] or r['floor_ms']['n'] > 0.9 * r['duration_s'] * 50     # the floor ran beside it
    tail = res['tail']
    assert len(tail['runs']) == 2 and set(tail['runs']) == set(tail['starts']) == set(tail['retention'])
    assert all(len(s) >= 3 for s in tail['starts'].values())


def test_every_table_run_is_kept_with_its_budget_verdicts_and_the_newest_is_the_table():
    b = _bench()
    res = json.loads(b.RESULTS_JSON.read_text())
    hist = res['history']
    assert len(hist) >= 2 and [h['when'] for h in hist] == sorted(h['when'] for h in hist)
    assert hist[-1] == b.history_entry(res['table'])         # the table shown is the newest run of the history
    for h in hist:
        assert sorted(r['hogs'] for r in h['rows']) == [0, 4, 8] and h['code']
        assert any(line.startswith('latency p99') for line in h['budget'])
    # the rendering shows every run, newest first
    md = b.render(res)
    rows = [line for line in md.split('Every run of this table', 1)[1].splitlines() if line.startswith('| 20')]
    assert [r.split(' | ')[0][2:] for r in rows] == [h['when'] for h in reversed(hist)]
