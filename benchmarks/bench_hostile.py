"""Benchmark (issue 14): the graph under attack, lockstep and realtime.

The whole graph runs as separate processes (plant, controller, recogniser, recorder: hev_experiments.graph) while
test/robustness/graph_attacker.py, a process of its own on the same domain, sends ``--count`` hostile messages on
every input topic (pedal, odom, accel, battery, powertrain, style estimate, torque command): forged sets 1 s ahead,
future-stamped floods, replayed sets, off-grid and far-future stamps, non-finite values, malformed messages, bad
style estimates, forged torque commands. Reported per mode, from the bag (the attacker's messages are marked and
left out) and /proc:

- lost steps: plant steps without a command of the controller, holes in the plant's steps, a run that did not
  finish (target 0);
- commands of the controller that are non-finite or out of the vehicle's limits (target 0);
- RSS growth of each node from the start of the attack to the end of the run (target < 20 MB);
- realtime: the plant's safe-command episodes (the machine's load alone causes some), how long the plant was on
  its safe command during the attack, and after the attack stopped (target: at most its watchdog period, 0.1 s).

    python benchmarks/bench_hostile.py [--count 10000] [--rate 2000] [--out runs/bench_hostile] [--modes ...]

Writes ``<out>/bench_hostile.json`` and ``<out>/bench_hostile.png``; exit 1 if a target is missed. Run it with
``nice -n 5`` on a shared machine; the realtime figures depend on the load (say which).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test' / 'robustness'))

from graph_attack_helpers import (bad_commands, graph_steps, rss_growth_mb, run_attacked_graph,  # noqa: E402
                                  safe_episodes, unanswered)

WATCHDOG_S = 0.1             # the plant's watchdog_s default (config/plant_sim.yaml)
RSS_TARGET_MB = 20.0


def bench_mode(mode: str, out: Path, count: int, rate: float, domain_id: int) -> dict:
    # lockstep runs ~10x real time or faster: 300 s of sim time outlast the attack; realtime: the attack (count /
    # rate seconds from 3 s of sim time on) plus 5 s
    # the attack starts once the nodes are warm (lockstep: 30 s of sim time, a few seconds of wall time)
    start = 30.0 if mode == 'lockstep' else 3.0
    t_end = 300.0 if mode == 'lockstep' else start + count / rate + 5.0
    print(f'{mode}: {count} hostile messages at <= {rate:g}/s, t_end {t_end:g} s ...', flush=True)
    t0 = time.monotonic()
    r = run_attacked_graph(out / mode, domain_id, mode, t_end,
                           ['--count', str(count), '--rate', str(rate), '--start-after-s', str(start)])
    wall = time.monotonic() - t0
    rep = r['attacker'] or {}
    res = {'mode': mode, 't_end_s': t_end, 'wall_s': round(wall, 1), 'run_error': r['error'],
           'attacker_rc': r['attacker_rc'], 'sent': rep.get('sent', 0), 'by_topic': rep.get('by_topic'),
           'by_kind': rep.get('by_kind')}
    if r['error'] is None or (r['bag'] / 'metadata.yaml').exists():
        steps = graph_steps(r['bag'])
        pedal = sorted(set(steps['pedal']))
        holes = sum(1 for a, b in zip(pedal, pedal[1:]) if b - a != 20_000_000)
        res.update(steps=len(pedal), unanswered=len(unanswered(steps)), holes=holes,
                   # (realtime: the controller's watchdog safe commands carry stamp 0 by design)
                   answered_twice=sum(1 for st, c in steps['cmds'].items() if len(c) > 1
                                      and not (mode == 'realtime' and st == 0)),
                   bad_commands=bad_commands(steps['cmds']), forged_recorded=steps['forged_recorded'])
        res['lost_steps'] = res['unanswered'] + holes + (0 if r['error'] is None else 1)
    else:
        res.update(lost_steps=None, bad_commands=None)
    if rep:
        res['attack_window_s'] = round(rep['t_last'] - rep['t_first'], 2)
        # from the last sample before the attack to the largest one until 5 s after it (the backlog drained); the
        # whole run too (a lockstep plant's and recorder's memory also grows with the run itself)
        res['rss_growth_mb'] = {k: round(v, 2) for k, v in rss_growth_mb(r['rss'], rep['t_first'],
                                                                           rep['t_last'] + 5.0).items()}
        res['rss_growth_run_mb'] = {k: round(v, 2) for k, v in rss_growth_mb(r['rss'], rep['t_first']).items()}
    res['rss'] = {k: [(round(t - (rep.get('t_first') or 0), 2), kb) for t, kb in v] for k, v in r['rss'].items()}
    if mode == 'realtime' and rep:
        eps = safe_episodes(r['logs'] / 'plant_sim.log')
        res['safe_episodes'] = [(round(a - rep['t_first'], 3), None if b is None else round(b - rep['t_first'], 3))
                                for a, b in eps]
        # how long the plant was on its safe command after the attack stopped: episodes running at its end or
        # beginning within 1 s after it (its backlog), counted from the end of the attack
        end = rep['t_last']
        stuck = [(b if b is not None else float('inf')) - max(a, end) for a, b in eps
                 if a <= end + 1.0 and (b is None or b > end)]
        res['safe_after_attack_s'] = round(max(stuck), 3) if stuck else 0.0
        res['safe_during_attack_s'] = round(sum(min(b if b is not None else end, end) - max(a, rep['t_first'])
                                                for a, b in eps if a < end and (b is None or b > rep['t_first'])), 3)
    return res


def figure(results: list[dict], path: Path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 4.2), squeeze=False)
    for ax, r in zip(axes[0], results):
        for name, samples in sorted(r['rss'].items()):
            if samples:
                t, kb = zip(*samples)
                ax.plot(t, [k / 1024 for k in kb], label=name)
        ax.axvspan(0.0, r.get('attack_window_s') or 0.0, color='tab:red', alpha=0.15, label='attack')
        if r['mode'] == 'realtime':
            for a, b in r.get('safe_episodes', []):
                ax.axvspan(a, b if b is not None else a + 1.0, color='k', alpha=0.3)
        ax.set_xlabel('wall time from the start of the attack [s]')
        ax.set_ylabel('RSS [MB]')
        growth = r.get('rss_growth_mb') or {}
        ax.set_title(f"{r['mode']}: {r['sent']} hostile msgs, lost steps {r.get('lost_steps')}, bad commands "
                     f"{r.get('bad_commands')}\nmax RSS growth {max(growth.values(), default=0):.1f} MB"
                     + (f", safe {r.get('safe_after_attack_s')} s after" if r['mode'] == 'realtime' else ''),
                     fontsize=9)
        ax.legend(fontsize=7, loc='lower right')
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--count', type=int, default=10_000, help='hostile messages per mode')
    ap.add_argument('--rate', type=float, default=2000.0, help='hostile messages per second at most')
    ap.add_argument('--modes', nargs='+', default=['lockstep', 'realtime'], choices=['lockstep', 'realtime'])
    ap.add_argument('--out', type=Path, default=ROOT / 'runs' / 'bench_hostile')
    ap.add_argument('--domain-id', type=int, default=60 + os.getpid() % 30)
    args = ap.parse_args(argv)
    if args.count < 1 or args.rate <= 0:
        print(f'error: --count {args.count} must be >= 1 and --rate {args.rate} > 0', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    results = [bench_mode(m, args.out, args.count, args.rate, args.domain_id + i) for i, m in enumerate(args.modes)]
    load = os.getloadavg()
    summary = {'load_avg_1_5_15': [round(x, 2) for x in load], 'cpus': os.cpu_count(), 'results': results}
    (args.out / 'bench_hostile.json').write_text(json.dumps(summary, indent=1))
    figure(results, args.out / 'bench_hostile.png')
    ok = True
    for r in results:
        growth = max((r.get('rss_growth_mb') or {}).values(), default=float('nan'))
        line = (f"{r['mode']:9s} sent {r['sent']:6d}  lost steps {r.get('lost_steps')}  bad commands "
                f"{r.get('bad_commands')}  max RSS growth {growth:.1f} MB  steps {r.get('steps')}  wall {r['wall_s']} s")
        if r['mode'] == 'realtime':
            line += (f"  safe during the attack {r.get('safe_during_attack_s')} s, after it {r.get('safe_after_attack_s')}"
                     f" s (episodes {len(r.get('safe_episodes', []))})")
        print(line)
        if r['run_error']:
            print(f"  run error: {r['run_error'].splitlines()[0]}")
        ok &= (r['sent'] >= args.count and r.get('lost_steps') == 0 and r.get('bad_commands') == 0
               and growth < RSS_TARGET_MB
               and (r['mode'] != 'realtime' or (r.get('safe_after_attack_s') or 0.0) <= WATCHDOG_S))
    print(f'load average {load[0]:.2f} on {os.cpu_count()} CPUs; {args.out / "bench_hostile.json"}, '
          f'{args.out / "bench_hostile.png"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
