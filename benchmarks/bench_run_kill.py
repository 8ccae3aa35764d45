"""Benchmark: how fast ``hev-run`` stops after one of its nodes is SIGKILLed, and how much a SIGKILLed recorder
loses (not a test; prints numbers, and ``run_all.py --only run_kill`` turns them into rows of the table in docs/performance.md).

    .venv/bin/python benchmarks/bench_run_kill.py [--victims plant_sim ecms_controller ...] [--reps 1]

For each victim: hev-run on a 400 s slice of the CCBC; once the plant has reached 45 s of sim time, SIGKILL the
victim and measure (wall time from the kill) when hev-run prints that it stops the graph, when the last node
process is gone, and when hev-run exits (after writing the partial metrics and report). The recorder's loss on
SIGKILL comes from benchmarks/bag_record_throughput.py --kill: the time between the newest message the bag
yields and the kill, for a steady stream (5000 msg/s).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from hev_experiments.graph import last_progress as _progress, run_processes as _procs

BIN = Path(sys.executable).parent
HERE = Path(__file__).resolve().parent
VICTIMS = ('ecms_controller', 'style_recognizer', 'plant_sim', 'hev_bag_record')
LABEL = 'moderate-3_ecms'


def measure(victim: str, domain_id: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        proc = subprocess.Popen([str(BIN / 'hev-run'), '--t-end', '400', '--driver', 'moderate-3', '--strategy',
                                 'ecms', '--out', str(out), '--domain-id', str(domain_id), '--no-figures'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            log = out / 'logs' / LABEL / 'plant_sim.log'
            deadline = time.monotonic() + 300
            while _progress(log) < 45.0:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f'hev-run made no progress: {proc.stderr.read()[-500:]}')
                time.sleep(0.05)
            pid = next(p for p, c in _procs(domain_id).items() if f'/{victim} ' in c + ' ')
            seen = {}

            def watch():
                for line in proc.stderr:
                    if 'stopping the graph' in line and 'said' not in seen:
                        seen['said'] = time.monotonic()
            reader = threading.Thread(target=watch, daemon=True)
            reader.start()
            os.kill(pid, signal.SIGKILL)
            t0 = time.monotonic()
            gone = None
            while proc.poll() is None:
                if gone is None and not [p for p, c in _procs(domain_id).items() if 'hev-run' not in c]:
                    gone = time.monotonic() - t0
                time.sleep(0.01)
            done = time.monotonic() - t0
            reader.join(timeout=5)
            said = seen['said'] - t0 if 'said' in seen else None
        finally:
            if proc.poll() is None:            # hev-run stops its graph on SIGINT; its nodes are in sessions of
                proc.send_signal(signal.SIGINT)  # their own, so a SIGKILL of hev-run alone would orphan them
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
            for pid in _procs(domain_id):
                os.kill(pid, signal.SIGKILL)
        metrics = json.loads((out / 'metrics.json').read_text())[LABEL]['metrics']
    return {'victim': victim, 'says_s': said, 'nodes_gone_s': gone if gone is not None else done, 'exit_s': done,
            'returncode': proc.returncode, 'partial': metrics.get('partial')}


def record_kill_loss(reps: int = 3) -> list[float]:
    """Seconds of log time between the newest recovered message and the SIGKILL (bag_record_throughput --kill)."""
    out = []
    for _ in range(reps):
        r = subprocess.run([sys.executable, str(HERE / 'bag_record_throughput.py'), '--rate', '5000', '--seconds', '4',
                            '--kill'], capture_output=True, text=True, timeout=120)
        m = re.search(r'recovered data ends ([0-9.]+) s before the kill', r.stdout)
        if not m:
            raise RuntimeError(f'bag_record_throughput --kill printed no loss figure: {r.stdout[-400:]} {r.stderr[-400:]}')
        out.append(float(m[1]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--victims', nargs='+', default=list(VICTIMS), choices=VICTIMS)
    ap.add_argument('--reps', type=int, default=1)
    args = ap.parse_args(argv)
    dom = 150 + os.getpid() % 40
    for v in args.victims:
        for _ in range(args.reps):
            r = measure(v, dom)
            print(f'{v:18} says it stops after {r["says_s"] or float("nan"):.2f} s, nodes gone after {r["nodes_gone_s"]:.2f} s, '
                  f'hev-run exits {r["returncode"]} after {r["exit_s"]:.2f} s (partial metrics: {r["partial"]})')
    loss = record_kill_loss()
    print(f'recorder SIGKILL: recovered data ends {statistics.median(loss):.3f} s (max {max(loss):.3f} s) before '
          f'the kill ({len(loss)} runs at 5000 msg/s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
