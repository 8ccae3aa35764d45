"""The realtime graph against the bare ping-pong floor at 0 / 4 / 8 CPU hogs, and the tail before / after the fix
(issue 28). Nothing here is a test: the table says which budget lines are met.

    bench_realtime.py [--loads 0,4,8] [--duration 120] [--in-process-duration 60]
        per load: N busy-loop processes (niceness 0, as the nodes), the realtime graph as hev-run --realtime runs it
        (plant, controller, recogniser, recorder in separate processes; moderate-3 / aecms_style) for --duration s of
        sim (= wall) time, and beside it -- same load, same time -- the bare two-process rclpy ping-pong at 50 Hz with
        the contract's state QoS (rt_echo.py --rate). Then the graph in one process with the largest load. Every
        figure of the graph comes from its bag: the plant's per-step verdicts and latencies (hev_experiments.deadlines),
        checked against the bag's stamps (audit: late/safe steps the plant did not count; commands after the last
        step). Writes the "table" part of benchmarks/realtime_results.json.
    bench_realtime.py --tail [--before 4201dde] [--duration 120] [--starts 5]
        the tail at sim time ~105 s and at step 0, measured with monotonic-clock probes (rt_probes.py) on the code at
        --before (git archive) and on the working tree, graph as the launch file starts it: one --duration run per
        version whose controller probe keeps a tuple per answer (as a list-based probe does) and forces one full
        collection at step 5900, and --starts short runs per version for step 0. Writes the "tail" part.
    bench_realtime.py --render [--docs]
        re-render benchmarks/realtime_results.md from the JSON; --docs (also after a run) puts it into
        docs/performance.md between its markers (test/docs/test_realtime_bench.py checks both).

Machine load: the 1-minute load average (os.getloadavg) just before each row starts (before its hogs), in the table.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS_JSON = HERE / 'realtime_results.json'
RESULTS_MD = HERE / 'realtime_results.md'
DOC = ROOT / 'docs' / 'performance.md'
BEGIN = '<!-- generated: benchmarks/realtime_results.md (do not edit here) -->'
END = '<!-- end of benchmarks/realtime_results.md -->'
#: issue 28's budget
P99_RATIO_MAX = 1.5
MAX_LATENCY_4HOGS_MS = 20.0
STEP_NS = 20_000_000


# ================================================================================================== load
class Hogs:
    """``n`` busy-loop processes at niceness 0 (the nodes' niceness), stopped by their pids."""

    def __init__(self, n: int):
        self.procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'], stdin=subprocess.DEVNULL,
                                       start_new_session=True) for _ in range(n)]

    def stop(self):
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait(10)


class Floor:
    """The bare ping-pong beside the graph: rt_echo.py (echo) and rt_echo.py --rate 50 (ping) on their own domain."""

    def __init__(self, domain_id: int, duration_s: float):
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        self.echo = subprocess.Popen([sys.executable, str(HERE / 'rt_echo.py')], env=env, start_new_session=True,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.ping = subprocess.Popen([sys.executable, str(HERE / 'rt_echo.py'), '--rate', '50', '--duration',
                                      str(duration_s)], env=env, start_new_session=True, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)

    def result(self) -> dict:
        try:
            out, err = self.ping.communicate(timeout=600)
        finally:
            self.echo.terminate()
            try:
                self.echo.wait(10)
            except subprocess.TimeoutExpired:
                self.echo.kill()
        lines = [ln for ln in out.splitlines() if ln.startswith('{')]
        if not lines:
            raise RuntimeError(f'rt_echo --rate gave no result: {err[-500:]}')
        return json.loads(lines[-1])


def _ms_or_none(x):
    return None if x is None else x * 1e3


def _handshake_ms(plant_log: Path) -> float | None:
    import re
    m = re.search(r'answered the first state after ([0-9.]+) ms', Path(plant_log).read_text(errors='replace'))
    return float(m.group(1)) if m else None


# ================================================================================================== the table
def table_row(n_hogs: int, duration: float, in_process: bool, out: Path, domain_id: int, fifo: int = 0) -> dict:
    from hev_experiments.deadlines import audit, deadline_metrics, deadline_trace
    from hev_experiments.offline import RunSpec
    from hev_experiments.online import run_graph, run_in_process
    spec = RunSpec(driver='moderate-3', strategy='aecms_style', t_end=duration)
    load = os.getloadavg()[0]
    hogs = Hogs(n_hogs)
    floor = None
    try:
        time.sleep(2.0)                         # the hogs running before anything starts
        # the floor runs beside the graph's whole run: start-up (discovery, handshake: ~5-10 s) + its duration
        floor = None if in_process else Floor(domain_id + 1, duration + 8.0)
        runner = run_in_process if in_process else run_graph
        info = runner(spec, out, domain_id, time_mode='realtime',
                      rt_params={'rt_priority': fifo, 'cpu_affinity': ''} if fifo else None)
        fl = floor.result() if floor is not None else None
    finally:
        hogs.stop()
        if floor is not None and floor.ping.poll() is None:
            floor.ping.kill()
            floor.echo.kill()
    dl = deadline_trace(info['bag'])
    m = deadline_metrics(dl)
    a = audit(info['bag'])
    logs = Path(info['logs']) if info['logs'] else None
    lat0 = dl['latency_s'][0]
    row = {'hogs': n_hogs, 'in_process': in_process, 'fifo': fifo, 'duration_s': duration,
           'load_1min': round(load, 2),
           'latency_ms': {k: m[f'rt_latency_{k}_ms'] for k in ('p50', 'p95', 'p99', 'max')},
           'period_error_ms': {'p99': m['rt_tick_error_p99_ms'], 'max': m['rt_tick_error_max_ms']},
           'steps': m['rt_steps'], 'on_time': m['rt_on_time'], 'late': m['rt_late'], 'safe': m['rt_safe'],
           'late_answers': m['rt_late_answers'], 'first_misses': m['rt_first_misses'][:10],
           'step0_state': int(dl['state'][0]), 'step0_latency_ms': None if lat0 != lat0 else float(lat0 * 1e3),
           'handshake_ms': (_handshake_ms(logs / 'plant_sim.log') if logs else
                            _ms_or_none((info.get('deadlines') or {}).get('start_answer_s'))),
           'audit': a, 'floor_ms': fl}
    return row


def run_table(args):
    loads = [int(x) for x in args.loads.split(',') if x.strip()]
    rows = []
    base = 40 + os.getpid() % 40
    with tempfile.TemporaryDirectory(prefix='bench_rt_') as tmp:
        for i, n in enumerate(loads):
            print(f'bench_realtime: {n} hogs, graph in separate processes, {args.duration:g} s ...', flush=True)
            rows.append(table_row(n, args.duration, False, Path(tmp) / f'sep{n}', base + 2 * i))
            print('  ' + _row_text(rows[-1]), flush=True)
        if args.fifo_priority and _fifo_allowed(args.fifo_priority):
            n = max(loads)
            print(f'bench_realtime: {n} hogs, plant and controller SCHED_FIFO {args.fifo_priority} ...', flush=True)
            rows.append(table_row(n, args.duration, False, Path(tmp) / f'fifo{n}', base + 24, args.fifo_priority))
            print('  ' + _row_text(rows[-1]), flush=True)
        if args.in_process_duration > 0:
            n = max(loads)
            print(f'bench_realtime: {n} hogs, all nodes in one process, {args.in_process_duration:g} s ...', flush=True)
            rows.append(table_row(n, args.in_process_duration, True, Path(tmp) / f'inproc{n}', base + 20))
            print('  ' + _row_text(rows[-1]), flush=True)
    return {'when': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'machine': _machine(), 'rows': rows}


def _fifo_allowed(priority: int) -> bool:
    r = subprocess.run([sys.executable, '-c', f'import os; os.sched_setscheduler(0, os.SCHED_FIFO, '
                        f'os.sched_param({int(priority)}))'], capture_output=True)
    if r.returncode:
        print(f'bench_realtime: SCHED_FIFO {priority} refused by the OS here: no SCHED_FIFO row', flush=True)
    return r.returncode == 0


def _row_text(r) -> str:
    lat, fl = r['latency_ms'], r['floor_ms']
    s = (f"latency p50/p95/p99/max {lat['p50']:.2f}/{lat['p95']:.2f}/{lat['p99']:.2f}/{lat['max']:.2f} ms, "
         f"{r['late']} late {r['safe']} safe, uncounted {r['audit']['uncounted']}, after the last step "
         f"{r['audit']['after_last']}")
    if fl:
        s += f"; floor p99/max {fl['p99_ms']:.2f}/{fl['max_ms']:.2f} ms"
    return s


def _machine() -> dict:
    return {'cpus': os.cpu_count(), 'python': platform.python_version(), 'machine': platform.machine()}


# ================================================================================================== the tail
def _tree(rev: str | None, tmp: Path) -> tuple[str, str, str]:
    """(PYTHONPATH, config dir, label) of the code at ``rev`` (git archive into ``tmp``) or of the working tree
    (None: '', '')."""
    if rev is None:
        return '', '', 'after (working tree)'
    dest = tmp / f'code-{rev}'
    dest.mkdir(parents=True, exist_ok=True)
    arch = subprocess.run(['git', '-C', str(ROOT), 'archive', rev, 'src', 'config'], capture_output=True, check=True)
    subprocess.run(['tar', '-x', '-C', str(dest)], input=arch.stdout, check=True)
    return (os.pathsep.join(str(p) for p in sorted((dest / 'src').iterdir()) if p.is_dir()), str(dest / 'config'),
            f'before ({rev})')


def _wrappers(tmp: Path) -> Path:
    """Executables named like the nodes' console scripts that run rt_probes.py with this interpreter."""
    d = tmp / 'probe-bin'
    d.mkdir(exist_ok=True)
    for exe, which in (('plant_sim', 'plant'), ('ecms_controller', 'controller')):
        p = d / exe
        p.write_text(f'#!{sys.executable}\nimport runpy, sys\nsys.argv.insert(1, {which!r})\n'
                     f'runpy.run_path({str(HERE / "rt_probes.py")!r}, run_name="__main__")\n')
        p.chmod(0o755)
    return d


def probed_run(code: tuple, probe_bin: Path, out: Path, t_end: float, domain_id: int, env_extra: dict) -> dict:
    """The graph as the launch file starts it (realtime, recorder included), plant and controller wrapped in
    rt_probes.py, the nodes importing the code of ``code`` (_tree: PYTHONPATH and config dir; '' = the working
    tree's)."""
    import hev_experiments.graph as G
    from hev_experiments.offline import RunSpec
    from hev_experiments.online import graph_nodes
    from hev_powertrain.paths import set_config_dir
    pythonpath, config_dir = code[0], code[1]
    spec = RunSpec(driver='moderate-3', strategy='aecms_style', t_end=t_end)
    find = G.find_executable
    saved = {k: os.environ.get(k) for k in ('PYTHONPATH', 'PROBE_OUT', 'HEV_CONFIG_DIR', *env_extra)}
    try:
        if config_dir:                  # its params files (the working tree's name parameters it does not know)
            set_config_dir(config_dir)  # graph_nodes passes --config-dir on to the nodes (this tree's switch) ...
            os.environ['HEV_CONFIG_DIR'] = config_dir   # ... and the baseline's code reads this variable instead
        nodes = graph_nodes(spec, out / 'bag', time_mode='realtime', recorder_stopped_last=False)
        G.find_executable = lambda pkg, exe: (str(probe_bin / exe) if exe in ('plant_sim', 'ecms_controller')
                                              else find(pkg, exe))
        os.environ.update({'PROBE_OUT': str(out / 'probe'), **env_extra})
        if pythonpath:
            os.environ['PYTHONPATH'] = pythonpath
        else:
            os.environ.pop('PYTHONPATH', None)
        G.GraphRun(nodes, main='plant_sim', domain_id=domain_id, log_dir=out / 'logs').run()
    finally:
        set_config_dir(None)
        G.find_executable = find
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    P = json.loads((out / 'probe' / 'plant.json').read_text())
    C = json.loads((out / 'probe' / 'controller.json').read_text())
    return analyse(P, C)


def analyse(P: dict, C: dict) -> dict:
    """Per step: latency (state published -> command taken; p50/p99/max and the worst steps from step 100 on), full
    collections (time since the plant's first state ~ sim time), the forced collection, step 0 and the steps at the
    start answered more than a period after their state."""
    import numpy as np
    pub = dict(zip((int(s) for s in P['pub_s']), P['pub_t']))
    take = {}
    for s, t in zip((int(s) for s in P['take_s']), P['take_t']):
        take.setdefault(s, t)
    ks = sorted(s for s in take if s in pub)
    lat = np.array([take[s] - pub[s] for s in ks]) * 1e3
    steps = np.array(ks, dtype=np.int64) // STEP_NS
    t0 = P['pub_t'][0]
    # mid-run figures from step 100 on (2 s): the start is the "step 0" part, measured over several starts
    mid = steps >= 100
    body, bsteps = (lat[mid], steps[mid]) if mid.any() else (lat, steps)
    order = np.argsort(body)[::-1][:5]
    out = {'answers': int(lat.size),
           'latency_ms': {'p50': float(np.percentile(body, 50)), 'p99': float(np.percentile(body, 99)),
                          'max': float(body.max())},
           'worst': [{'step': int(bsteps[i]), 'latency_ms': round(float(body[i]), 2)} for i in order],
           'step0_latency_ms': float(lat[0]) if ks and ks[0] == 0 else None,
           'start_over_20ms': int(_leading(lat, 20.0)),
           # full collections not forced by the probe (the forced one starts inside its own timing)
           'gc_full': {w: [{'t_s': round(t - t0, 2), 'ms': round(d * 1e3, 2)} for t, d in zip(X['gc2_t'], X['gc2_d'])
                           if not any(0.0 <= t - f <= 0.005 for f in C.get('forced_t', []))]
                       for w, X in (('plant', P), ('controller', C))},
           'forced_collect': [{'t_s': round(t - t0, 2), 'ms': round(d * 1e3, 2)}
                              for t, d in zip(C.get('forced_t', []), C.get('forced_d', []))]}
    if C.get('ready_t'):
        # > 0: the plant's first state went out before the controller could answer at all (outputs unmatched)
        out['controller_ready_after_first_state_ms'] = (C['ready_t'][0] - t0) * 1e3
    resp = np.array(C['resp_t1']) - np.array(C['resp_t0'])
    if resp.size:
        out['controller_step_ms'] = {'step0': float(resp[0] * 1e3), 'p50': float(np.median(resp) * 1e3),
                                     'p99': float(np.percentile(resp, 99) * 1e3), 'max': float(resp.max() * 1e3)}
    return out


def retention(code: tuple, t_end: float, domain_id: int) -> dict:
    """rt_probes.py retention: the live objects of the three nodes in one process at step 100 and at the end of a
    lockstep run of ``t_end`` s, and the full collections in between, on the code of ``code``."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    if code[0]:
        env.update(PYTHONPATH=code[0], HEV_CONFIG_DIR=code[1])     # the baseline's code reads its config dir from it
    r = subprocess.run([sys.executable, str(HERE / 'rt_probes.py'), 'retention', str(t_end), str(domain_id)],
                       env=env, capture_output=True, text=True, timeout=1800)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith('{')]
    if r.returncode or not lines:
        raise RuntimeError(f'rt_probes.py retention failed: {r.stderr[-1500:]}')
    out = json.loads(lines[-1])
    out['t_end_s'] = t_end
    return out


def _leading(lat, limit_ms) -> int:
    n = 0
    for x in lat:
        if x <= limit_ms:
            break
        n += 1
    return n


def run_tail(args):
    import hev_experiments  # noqa: F401 - the working tree's, for graph_nodes
    res = {'when': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'before_rev': args.before,
           'duration_s': args.duration, 'collect_step': args.collect_step, 'runs': {}, 'starts': {}}
    if args.starts_only:            # keep the long runs (and the retention counts) of the last --tail
        old = args.previous.get('tail') or {}
        res.update({k: old[k] for k in ('when', 'duration_s', 'collect_step', 'runs', 'retention') if k in old})
        res['starts_when'] = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    base = 100 + os.getpid() % 60
    with tempfile.TemporaryDirectory(prefix='bench_rt_tail_') as tmp:
        tmp = Path(tmp)
        bins = _wrappers(tmp)
        for i, rev in enumerate((args.before, None)):
            code = _tree(rev, tmp)
            label = code[2]
            if not args.starts_only:
                load = os.getloadavg()[0]
                print(f'bench_realtime --tail: {label}, {args.duration:g} s ...', flush=True)
                r = probed_run(code, bins, tmp / f'long{i}', args.duration, base + i,
                               {'PROBE_RETAIN': '1', 'PROBE_COLLECT_STEP': str(args.collect_step)})
                r['load_1min'] = round(load, 2)
                res['runs'][label] = r
                print(f'  worst {r["worst"][:3]}, full collections {r["gc_full"]}, forced {r["forced_collect"]}',
                      flush=True)
            starts = []
            for j in range(args.starts):
                s = probed_run(code, bins, tmp / f'start{i}-{j}', 4.0, base + 10 + i, {})
                starts.append({'step0_latency_ms': s['step0_latency_ms'], 'start_over_20ms': s['start_over_20ms'],
                               'controller_step0_ms': s.get('controller_step_ms', {}).get('step0'),
                               'ready_after_first_state_ms': s.get('controller_ready_after_first_state_ms'),
                               'handshake_ms': _handshake_ms(tmp / f'start{i}-{j}' / 'logs' / 'plant_sim.log')})
            res['starts'][label] = starts
            print(f'  starts: {starts}', flush=True)
            if not args.starts_only:
                res.setdefault('retention', {})[label] = retention(code, args.retention_t_end, base + 30 + i)
                print(f'  retention: {res["retention"][label]}', flush=True)
    return res


# ================================================================================================== output
def _code_rev() -> str:
    """The code a table run measured: ``git describe --always --dirty`` of this checkout (``-dirty``: with
    uncommitted changes), or 'unknown' outside git."""
    try:
        return subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip() or 'unknown'
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


#: misses within this many steps of the clock's start are the start's (the warm-ups and the handshake), the rest the
#: run's; 50 steps = the first second
START_STEPS = 50


def history_entry(t: dict) -> dict:
    """One table run's budget figures, kept in ``history``: the machine is shared and one run's p99 and maximum move
    from run to run, so every run of the table stays in the results (the docs show them all, the newest first)."""
    sep = [r for r in t['rows'] if not r['in_process'] and not r.get('fifo') and r['floor_ms']]
    return {'when': t['when'], 'code': t.get('code', 'unknown'),
            'rows': [{'hogs': r['hogs'], 'p99_ms': r['latency_ms']['p99'], 'floor_p99_ms': r['floor_ms']['p99_ms'],
                      'max_ms': r['latency_ms']['max'], 'late': r['late'], 'safe': r['safe'],
                      'load_1min': r['load_1min']} for r in sep],
            'start_misses': {kind: sum(sum(1 for k in r['first_misses'] if k < START_STEPS)
                                       for r in t['rows'] if r['in_process'] == (kind == 'in_process'))
                             for kind in ('separate', 'in_process')},
            'budget': budget_lines(t)}


def _f(x, spec='{:.2f}') -> str:
    return '—' if x is None else spec.format(x)


def render(res: dict) -> str:
    """The markdown of realtime_results.json (the docs quote it whole)."""
    md = []
    t = res.get('table')
    if t:
        md.append(f'Realtime graph (plant, controller, recogniser, recorder; moderate-3 / aecms_style; '
                  f'`benchmarks/bench_realtime.py`, {t["when"]}, {t["machine"]["cpus"]} cores). Latency = the '
                  'state of step k published -> command k taken by the plant, from the plant\'s per-step verdicts '
                  'in the bag; floor = the bare two-process rclpy ping-pong at 50 Hz with the same QoS, run beside '
                  'the graph under the same hogs; load = the 1-minute load average before the row started.\n')
        md.append('| load | latency p50 / p95 / p99 / max [ms] | step 0 | plant period error p99 / max [ms] | '
                  'bare round trip p99 / max [ms] | p99 / floor p99 | late / safe steps (uncounted) | commands after '
                  'the last step |')
        md.append('|---|---|---|---|---|---|---|---|')
        for r in t['rows']:
            lat, pe, fl = r['latency_ms'], r['period_error_ms'], r['floor_ms']
            what = (('all nodes in one process, ' if r['in_process'] else '')
                    + (f'{r["hogs"]} CPU hogs' if r['hogs'] else 'no hogs')
                    + (f', plant + controller SCHED_FIFO {r["fifo"]}' if r.get('fifo') else '')
                    + f' ({r["duration_s"]:g} s, load {r["load_1min"]:.2f})')
            s0 = ('on time' if r['step0_state'] == 0 else ('late' if r['step0_state'] == 1 else 'safe')) + \
                (f' (handshake {r["handshake_ms"]:.1f} ms)' if r.get('handshake_ms') is not None else '')
            ratio = lat['p99'] / fl['p99_ms'] if fl else None
            md.append(f'| {what} | {_f(lat["p50"])} / {_f(lat["p95"])} / {_f(lat["p99"])} / {_f(lat["max"])} | {s0} | '
                      f'{_f(pe["p99"])} / {_f(pe["max"])} | '
                      + (f'{fl["p99_ms"]:.2f} / {fl["max_ms"]:.2f}' if fl else '—') + ' | '
                      + (_f(ratio) + ('' if ratio <= P99_RATIO_MAX else ' **(> 1.5)**') if ratio is not None else '—')
                      + f' | {r["late"]} / {r["safe"]} ({r["audit"]["uncounted"]}) | {r["audit"]["after_last"]} |')
        md.append('')
        md.append('Budget (issue 28): ' + '; '.join(budget_lines(t)) + '.\n')
    hist = res.get('history')
    if hist:
        md.append('Every run of this table (newest first; the budget verdicts of one run move with what else the '
                  'shared machine ran; code = `git describe --dirty` of the checkout measured, "-dirty" = with '
                  f'uncommitted changes; start misses = late or safe steps within the first {START_STEPS} steps of '
                  'the clock, in the rows of separate processes (SCHED_FIFO row included) / in the one-process row):\n')
        md.append('| run | code | p99 / floor p99 at 0 / 4 / 8 hogs | max at 4 hogs [ms] | late / safe at 0, 4, 8 '
                  'hogs | start misses | p99 budget | 4-hog max budget |')
        md.append('|---|---|---|---|---|---|---|---|')
        for h in reversed(hist):
            by = {r['hogs']: r for r in h['rows']}
            ratio = ' / '.join(_f(by[n]['p99_ms'] / by[n]['floor_p99_ms']) if n in by else '—' for n in (0, 4, 8))
            late = ', '.join(f'{by[n]["late"]} / {by[n]["safe"]}' if n in by else '—' for n in (0, 4, 8))
            verdict = {line.split(':')[0]: ('met' if ': met' in line else 'missed') for line in h['budget']}
            p99v = next((v for k, v in verdict.items() if k.startswith('latency p99')), '—')
            maxv = next((v for k, v in verdict.items() if k.startswith('max latency')), '—')
            md.append(f'| {h["when"]} | {h["code"]} | {ratio} | {_f(by[4]["max_ms"]) if 4 in by else "—"} | {late} | '
                      f'{h["start_misses"]["separate"]} / {h["start_misses"]["in_process"]} | {p99v} | {maxv} |')
        md.append('')
    tail = res.get('tail')
    if tail:
        md.append(f'The tail, before ({tail["before_rev"]}) and after, measured with monotonic-clock probes around the '
                  'plant\'s publish / take and the controller\'s answer (`benchmarks/rt_probes.py`; graph as the '
                  f'launch file starts it; {tail["when"]}). One {tail["duration_s"]:g} s run per version whose '
                  'controller probe keeps one tuple per answer (as a probe written with Python lists does) and forces '
                  f'a full collection at step {tail["collect_step"]}; the start over several short runs '
                  f'({tail.get("starts_when", tail["when"])}): "ready" = when the controller could first answer '
                  '(its outputs and inputs matched), relative to the plant\'s first state [ms]; before: the latency '
                  'of step 0 (and how many steps at the start took more than a period); after: the start handshake '
                  '(the clock starts at the answer to the first state):\n')
        md.append('| version | latency p50 / p99 / max [ms] | worst steps [ms] | full collections (t [s]: ms) | '
                  f'forced full collection at step {tail["collect_step"]} | the starts [ms] |')
        md.append('|---|---|---|---|---|---|')
        for label, r in sorted(tail['runs'].items(), key=lambda kv: not kv[0].startswith('before')):
            lat = r['latency_ms']
            worst = ', '.join(f'{w["step"]}: {w["latency_ms"]:.1f}' for w in r['worst'][:3])
            gcs = '; '.join(f'{w} {g["t_s"]:.1f}: {g["ms"]:.1f}' for w, lst in r['gc_full'].items() for g in lst
                            if g['t_s'] > 0) or 'none during the run'
            forced = ', '.join(f'{g["ms"]:.1f} ms' for g in r['forced_collect']) or '—'
            st = tail['starts'].get(label, [])
            s0 = ', '.join(_start(s) for s in st)
            md.append(f'| {label} (load {r["load_1min"]:.2f}) | {lat["p50"]:.2f} / {lat["p99"]:.2f} / '
                      f'{lat["max"]:.2f} | {worst} | {gcs} | {forced} | {s0} |')
        md.append('')
        ret = tail.get('retention')
        if ret:
            md.append('What the nodes themselves keep per step (`rt_probes.py retention`: the three nodes in one '
                      'process, lockstep): ' + '; '.join(
                          f'{label}: {r["objects_at_step_100"]} live objects at step 100, {r["objects_at_end"]} at '
                          f'step {r["steps"]} ({r["t_end_s"]:g} s), {r["full_collections_after_step_100"]} full '
                          'collections in between'
                          for label, r in sorted(ret.items(), key=lambda kv: not kv[0].startswith('before'))) + '.\n')
    return '\n'.join(md).rstrip() + '\n'


def _start(s) -> str:
    ready = s.get('ready_after_first_state_ms')
    r = '' if ready is None else (f'ready {ready:+.1f}; ' if abs(ready) < 1e4 else '')
    if s.get('handshake_ms') is not None:
        return f'{r}handshake {s["handshake_ms"]:.1f}, then on time'
    x = s['step0_latency_ms']
    return f'{r}step 0 {x:.1f}' + (f' ({s["start_over_20ms"]} steps > 20 ms)' if s['start_over_20ms'] else '')


def budget_lines(t: dict) -> list[str]:
    out = []
    sep = [r for r in t['rows'] if not r['in_process'] and not r.get('fifo') and r['floor_ms']]
    ok = all(r['latency_ms']['p99'] <= P99_RATIO_MAX * r['floor_ms']['p99_ms'] for r in sep)
    out.append(f'latency p99 <= {P99_RATIO_MAX:g}x the bare round-trip p99 at every load: '
               + ('met' if ok else '**missed**'))
    four = [r for r in sep if r['hogs'] == 4]
    if four:
        ok = all(r['latency_ms']['max'] <= MAX_LATENCY_4HOGS_MS for r in four)
        out.append(f'max latency <= {MAX_LATENCY_4HOGS_MS:g} ms with 4 hogs: {"met" if ok else "**missed**"} '
                   f'({", ".join(_f(r["latency_ms"]["max"]) for r in four)} ms)')
    unc = sum(r['audit']['uncounted'] for r in t['rows'])
    out.append(f'late or safe steps not counted (checked against the bag\'s stamps): {unc}'
               + ('' if unc == 0 else ' **(budget 0)**'))
    if all('inconsistent' in r['audit'] for r in t['rows']):
        bad = sum(r['audit']['inconsistent'] for r in t['rows'])
        n = sum(r['audit']['checked'] for r in t['rows'])
        out.append(f'verdicts contradicted by the torques applied: {bad} (of {n} steps compared)')
    after = sum(r['audit']['after_last'] for r in t['rows'])
    out.append(f'commands after the last step: {after}' + ('' if after == 0 else ' **(budget 0)**'))
    return out


def write_outputs(res: dict, docs: bool):
    RESULTS_JSON.write_text(json.dumps(res, indent=2, sort_keys=True) + '\n')
    RESULTS_MD.write_text(render(res))
    if docs:
        put_in_docs(RESULTS_MD.read_text())


def put_in_docs(md: str, doc: Path = DOC):
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f'{doc}: the markers {BEGIN!r} / {END!r} are missing')
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(head + BEGIN + '\n' + md + END + tail)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--loads', default='0,4,8', help='CPU hogs per row')
    p.add_argument('--duration', type=float, default=120.0, help='sim (= wall) seconds per realtime run')
    p.add_argument('--in-process-duration', type=float, default=60.0, help='the in-process row (0: none)')
    p.add_argument('--fifo-priority', type=int, default=10,
                   help='a row with the largest load and plant + controller on SCHED_FIFO at this priority, where the '
                        'OS allows it (0: none)')
    p.add_argument('--tail', action='store_true', help='the before / after tail measurement instead of the table')
    p.add_argument('--before', default='4201dde', help='--tail: the commit before the fix')
    p.add_argument('--starts', type=int, default=5, help='--tail: short runs per version for step 0')
    p.add_argument('--retention-t-end', type=float, default=300.0,
                   help='--tail: sim seconds of the in-process lockstep run that counts the live objects')
    p.add_argument('--starts-only', action='store_true',
                   help='--tail: only the short runs for step 0 (the long runs of the last --tail are kept)')
    p.add_argument('--collect-step', type=int, default=5900,
                   help='--tail: the step before which the controller probe forces a full collection')
    p.add_argument('--render', action='store_true', help='only re-render the markdown from the JSON')
    p.add_argument('--docs', action='store_true', help='also put the markdown into docs/performance.md')
    args = p.parse_args(argv)
    res = json.loads(RESULTS_JSON.read_text()) if RESULTS_JSON.exists() else {}
    args.previous = res
    if not args.render:
        if args.tail:
            res['tail'] = run_tail(args)
        else:
            res['table'] = run_table(args)
            res['table']['code'] = _code_rev()
            res.setdefault('history', []).append(history_entry(res['table']))
    write_outputs(res, args.docs)
    print(RESULTS_MD.read_text())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
