"""Issue 9, faults: ``hev-run`` with one of its node processes killed (SIGKILL) mid-run.

Each case starts hev-run on a 400 s slice, waits until the plant has made progress, SIGKILLs one node and expects:
hev-run fails fast (exit 1, well before the slice could have ended) naming that node and showing its log tail;
no process of the run is left; the bag of what was recorded opens and yields the messages; metrics.json holds the
metrics of the recorded part, flagged partial. Killing the recorder leaves a truncated bag: the reader recovers it
up to the last complete chunk and the metrics are computed from that, flagged partial.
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

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
T_END = 400.0
LABEL = 'moderate-3_ecms'


def _procs(domain_id: int) -> dict[int, str]:
    """pid -> command line of live processes started by a hev-run on this domain id."""
    out = {}
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / 'environ').read_bytes().split(b'\0')
            cmd = (d / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain_id}'.encode() in env and any(e.startswith(b'HEV_RUN_ID=') for e in env):
            out[int(d.name)] = cmd
    return out


def _progress(log: Path) -> float:
    try:
        lines = [ln for ln in log.read_text(errors='replace').splitlines() if 'progress t=' in ln]
    except OSError:
        return -1.0
    return float(lines[-1].split('progress t=')[1].split('/')[0]) if lines else -1.0


@pytest.mark.parametrize('victim', ['ecms_controller', 'style_recognizer', 'plant_sim', 'hev_bag_record'])
def test_hev_run_fails_fast_and_keeps_the_bag_when_a_node_is_killed(tmp_path, domain_id, victim):
    out = tmp_path / 'run'
    proc = subprocess.Popen([str(BIN / 'hev-run'), '--t-end', str(T_END), '--driver', 'moderate-3', '--strategy',
                             'ecms', '--out', str(out), '--domain-id', str(domain_id), '--no-figures'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        plant_log = out / 'logs' / LABEL / 'plant_sim.log'
        deadline = time.monotonic() + 90.0
        while _progress(plant_log) < 45.0:          # the bus has started (t > 30 s) and the bag has chunks
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, f'no progress: {plant_log.read_text() if plant_log.exists() else ""}'
            time.sleep(0.2)
        pids = [pid for pid, cmd in _procs(domain_id).items() if f'/{victim} ' in cmd + ' ']
        assert len(pids) == 1, _procs(domain_id)
        os.kill(pids[0], signal.SIGKILL)
        t_kill = time.monotonic()
        stdout, stderr = proc.communicate(timeout=90.0)
        took = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 1, stdout + stderr
    assert f'{victim} exited' in stderr and 'code -9' in stderr, stderr
    assert '$ ' in stderr                          # the log tail (it starts with the command line) is shown
    assert not _procs(domain_id), f'left behind: {_procs(domain_id)}'

    bag = out / 'bags' / LABEL
    reader = BagReader(bag)
    msgs = list(reader.messages(raise_on_error=False))
    assert len(msgs) > 1000
    if victim != 'hev_bag_record':
        assert reader.error is None                # the recorder was stopped cleanly: a complete bag
        assert (bag / 'metadata.yaml').is_file()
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
        assert m2['partial'] is True and m2['xi_l_per_100km'] == m['xi_l_per_100km']
    print(f'{victim}: hev-run failed {took:.1f} s after the kill; {len(msgs)} messages readable, '
          f'{m["duration_s"]:.1f} s evaluated ({m["partial_reason"][:120]})')
