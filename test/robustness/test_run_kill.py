"""Issues 9 and 14, faults: ``hev-run`` with one of its node processes killed (SIGKILL) mid-run, or interrupted.

Each case starts hev-run on a 400 s slice, waits until the plant has made progress, SIGKILLs one node and expects:
hev-run fails fast (exit 1, well before the slice could have ended) naming that node and showing its log tail;
no process of the run is left; the bag of what was recorded opens and yields the messages; metrics.json holds the
metrics of the recorded part, flagged partial. Killing the recorder leaves a truncated bag: the reader recovers it
up to the last complete chunk and the metrics are computed from that, flagged partial; ``hev-bag-reindex`` makes it
whole again.

Issue 14 case 3: the bag is complete up to the failure — every plant topic and the controller's commands hold
every step from 0 to their last one (no hole), and the survivors' topics reach the last step that was published
(what the killed node had not delivered to the recorder yet is lost with it; the test prints how much). Case 9: a run stopped by Ctrl-C leaves a finalised bag
that ``hev-eval`` flags partial (the sim time short of the slice), while a complete run's bag is not flagged.
The time from the kill to hev-run's exit is printed; benchmarks/bench_run_kill.py measures it for docs/robustness.md.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hev_bag_tools.bag_reader import BagReader
from hev_experiments.graph import last_progress, run_processes

from child_process import sigint_default

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
T_END = 400.0
LABEL = 'moderate-3_ecms'
STEP_NS = 20_000_000
PLANT_TOPICS = ('/hev/driver/pedal', '/hev/vehicle/odom', '/hev/vehicle/accel', '/hev/battery/state',
                '/hev/powertrain/state', '/hev/plant/diagnostics')


def step_stamps(bag) -> dict[str, list[int]]:
    """Per plant topic and for the torque commands: the step indices in the bag, in log-time order; and the
    counts of the controller's EF and mode messages (unstamped)."""
    from hev_bag_tools.inproc import cdr_stamp_ns
    from hev_msgs_py import cdr
    out: dict = {t: [] for t in (*PLANT_TOPICS, '/hev/ecms/torque_cmd')}
    counts = {'/hev/ecms/equivalence_factor': 0, '/hev/ecms/mode': 0}
    for m in BagReader(bag).messages(raise_on_error=False):
        if m.topic in PLANT_TOPICS:
            out[m.topic].append(cdr_stamp_ns(m.data) // STEP_NS)
        elif m.topic == '/hev/ecms/torque_cmd':
            out[m.topic].append(cdr.command(m.data).stamp_ns // STEP_NS)
        elif m.topic in counts:
            counts[m.topic] += 1
    return out, counts


def check_complete_up_to_the_failure(bag, victim: str) -> str:
    """Issue 14 case 3 (module docstring); returns a one-line summary with what the killed node lost.

    What a survivor sent is all in the bag. What the killed node had sent but the recorder had not received yet —
    samples the transport dropped on the way to a recorder starved of CPU, waiting for the writer's next
    heartbeat to be sent again — died with it: no bound is asserted on that (measured: up to 700 steps of a
    killed controller's commands with the machine's load around 12), only that what it has is a gap-free prefix."""
    steps, counts = step_stamps(bag)
    for t, ks in steps.items():
        holes = sorted(set(range(max(ks) + 1)) - set(ks))[:10] if ks else []
        assert ks == list(range(len(ks))), f'{t}: holes in the steps recorded: {holes}'
    last = {t: len(ks) - 1 for t, ks in steps.items()}
    plant_last = max(last[t] for t in PLANT_TOPICS)
    cmd_last = last['/hev/ecms/torque_cmd']
    lost = ''
    if victim == 'plant_sim':
        lost = f'; the killed plant\'s topics end up to {plant_last - min(last[t] for t in PLANT_TOPICS)} steps apart'
    else:                                          # the plant survived: every step it published is in the bag
        assert all(last[t] == plant_last for t in PLANT_TOPICS), last
    if victim == 'ecms_controller':
        assert cmd_last <= plant_last, (cmd_last, plant_last)
        lost = f'; the killed controller\'s commands end {plant_last - 1 - cmd_last} steps before the plant\'s last step'
    else:                                          # the controller survived: it answered every step it got
        if victim != 'plant_sim':
            assert cmd_last >= plant_last - 1, (cmd_last, plant_last)
        assert all(n == cmd_last + 1 for n in counts.values()), (counts, cmd_last)
    return f'plant topics to step {plant_last}, commands to step {cmd_last}{lost}'


_procs = run_processes
_progress = last_progress


def _reap(proc, domain_id: int) -> None:
    """After a failed test: stop hev-run (SIGINT stops its graph; its nodes run in sessions of their own, so
    SIGKILLing hev-run alone would orphan them), then kill whatever of its run is left."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    for pid in run_processes(domain_id):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _start_run(out: Path, domain_id: int, until_s: float = 45.0) -> subprocess.Popen:
    """hev-run on the 400 s slice, returned once the plant has reached ``until_s`` of sim time (the bus has started
    at 30 s and the bag has chunks); a generous cap on the wait, not a deadline."""
    proc = subprocess.Popen(sigint_default([str(BIN / 'hev-run'), '--t-end', str(T_END), '--driver', 'moderate-3',
                                            '--strategy', 'ecms', '--out', str(out), '--domain-id', str(domain_id),
                                            '--no-figures']),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    plant_log = out / 'logs' / LABEL / 'plant_sim.log'
    deadline = time.monotonic() + 300.0
    while _progress(plant_log) < until_s:
        if proc.poll() is not None or time.monotonic() > deadline:
            _reap(proc, domain_id)
            pytest.fail(f'no progress: {proc.communicate()}')
        time.sleep(0.2)
    return proc


@pytest.mark.parametrize('victim', ['ecms_controller', 'style_recognizer', 'plant_sim', 'hev_bag_record'])
def test_hev_run_fails_fast_and_keeps_the_bag_when_a_node_is_killed(tmp_path, domain_id, victim):
    out = tmp_path / 'run'
    proc = _start_run(out, domain_id)
    try:
        pids = [pid for pid, cmd in _procs(domain_id).items() if f'/{victim} ' in cmd + ' ']
        assert len(pids) == 1, _procs(domain_id)
        os.kill(pids[0], signal.SIGKILL)
        t_kill = time.monotonic()
        stdout, stderr = proc.communicate(timeout=90.0)
        took = time.monotonic() - t_kill
    finally:
        _reap(proc, domain_id)
    assert proc.returncode == 1, stdout + stderr
    assert f'{victim} exited' in stderr and 'code -9' in stderr, stderr
    assert '$ ' in stderr                          # the log tail (it starts with the command line) is shown
    assert not _procs(domain_id), f'left behind: {_procs(domain_id)}'

    bag = out / 'bags' / LABEL
    reader = BagReader(bag)
    msgs = list(reader.messages(raise_on_error=False))
    assert len(msgs) > 1000
    completeness = 'recorder killed'
    if victim != 'hev_bag_record':
        assert reader.error is None                # the recorder was stopped cleanly: a complete bag
        assert (bag / 'metadata.yaml').is_file()
        completeness = check_complete_up_to_the_failure(bag, victim)
    metrics = json.loads((out / 'metrics.json').read_text())
    m = metrics[LABEL]['metrics']
    assert m['partial'] is True and m['partial_reason']
    assert 1.0 < m['duration_s'] < T_END and m['distance_km'] >= 0.0
    assert 'Partial results' in (out / 'report.md').read_text()
    if victim == 'hev_bag_record':
        # the truncated bag on its own: hev-eval refuses it as complete, and evaluates it with --partial
        r = subprocess.run([str(BIN / 'hev-eval'), str(bag)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 1 and 'file breaks at byte' in r.stderr and '--partial' in r.stderr, r.stderr
        assert 'Traceback' not in r.stderr
        r = subprocess.run([str(BIN / 'hev-eval'), str(bag), '--partial', '--json', str(tmp_path / 'm.json')],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert 'PARTIAL' in r.stderr and 'equivalent fuel consumption' in r.stdout
        m2 = json.loads((tmp_path / 'm.json').read_text())[str(bag)]
        # the same numbers as hev-run's (NaN when the readable part ends before the bus moved: 0 km)
        assert m2['partial'] is True and (m2['xi_l_per_100km'] == m['xi_l_per_100km']
                                          or m2['xi_l_per_100km'] != m2['xi_l_per_100km'] != m['xi_l_per_100km'])
        # issue 14 case 4: hev-bag-reindex makes the file whole: it then reads without a break (its last steps are
        # still incomplete: the recorder takes its topics' queues at different paces), and the run is partial
        r = subprocess.run([str(BIN / 'hev-bag-reindex'), str(bag)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and (bag / 'metadata.yaml').is_file(), r.stderr
        assert BagReader(bag).message_count == len(list(BagReader(bag).messages())) == len(msgs)
        r = subprocess.run([str(BIN / 'hev-eval'), str(bag), '--partial'], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0 and 'PARTIAL' in r.stderr and 'did not finish its cycle' in r.stderr, r.stderr
        assert 'file breaks' not in r.stderr, r.stderr
    print(f'{victim}: hev-run failed {took:.1f} s after the kill; {len(msgs)} messages readable, '
          f'{m["duration_s"]:.1f} s evaluated ({m["partial_reason"][:120]}); {completeness}')


def test_ctrl_c_leaves_a_finalised_bag_that_hev_eval_flags_partial(tmp_path, domain_id):
    out = tmp_path / 'run'
    proc = _start_run(out, domain_id)
    try:
        proc.send_signal(signal.SIGINT)            # Ctrl-C
        stdout, stderr = proc.communicate(timeout=90.0)
    finally:
        _reap(proc, domain_id)
    assert proc.returncode == 130 and 'interrupted' in stderr, stderr
    assert not _procs(domain_id)
    bag = out / 'bags' / LABEL
    reader = BagReader(bag)
    assert reader.metadata is not None and len(list(reader.messages())) == reader.message_count   # finalised
    check_complete_up_to_the_failure(bag, victim='')
    r = subprocess.run([str(BIN / 'hev-eval'), str(bag), '--json', str(tmp_path / 'm.json')], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'PARTIAL' in r.stderr and 'did not finish its cycle' in r.stderr, r.stderr
    m = json.loads((tmp_path / 'm.json').read_text())[str(bag)]
    assert m['partial'] is True and f'of {T_END:.2f} s' in m['partial_reason'], m['partial_reason']
    assert m['duration_s'] < T_END / 2


def test_readme_stop_figures_are_the_benchmark_s():
    """The docs' "hev-run exits within ..." figures are benchmarks/bench_run_kill.py's (run_all.py --only run_kill),
    not typed by hand."""
    import re
    root = Path(__file__).resolve().parents[2]
    rows = json.loads((root / 'benchmarks' / 'results.json').read_text())['rows']
    stop = next(r for r in rows if r['figure'].startswith('hev-run stops after a node is SIGKILLed'))
    loss = next(r for r in rows if r['figure'].startswith('recorder SIGKILL: data lost'))
    readme = '\n'.join(p.read_text() for p in (root / 'docs').glob('*.md'))      # robustness.md, performance.md
    gone = max(float(x) for x in re.findall(r'nodes gone ([0-9.]+) s', stop['how']))
    assert f'hev-run exits\n  within {stop["value"]} s of the kill' in readme or \
        f'hev-run exits within {stop["value"]} s of the kill' in readme
    assert f'every node process gone within {gone} s' in readme
    for r in (stop, loss):
        assert f'| {r["figure"]} | {r["value"]} {r["unit"]} |' in readme, r['figure']
    assert loss['value'] < 1.0
