"""The three executables as separate processes, started the way ``ros2 run`` would (console scripts next to
sys.executable, ``--ros-args --params-file config/<node>.yaml -p ...``), on a private ROS_DOMAIN_ID, over a 40 s
slice of the CCBC: the plant runs the slice in lockstep and exits 0 by itself; SIGINT then stops the recogniser
and the controller, each with exit status 0 within a few seconds; no process (or process group) is left."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hev_powertrain.paths import config_path
from waits import wait_process

pytestmark = pytest.mark.slow

T_END = 40.0
N_STEPS = int(T_END / 0.02)
BIN = Path(sys.executable).parent
START_AND_RUN_TIMEOUT = 45.0      # s wall without a new line in the plant's log (start-up: ~2-5 s per interpreter)
# s wall: SIGINT -> exit. A cap that catches a hang, not a speed figure (issue 14 case 10): run_node waits at most
# 5 s for acknowledgements, then tears down (~0.5-1 s idle); 5x that on a machine 5x slower is 30 s, plus margin
STOP_TIMEOUT = 40.0


def _cmd(exe: str, params: dict) -> list[str]:
    args = [str(BIN / exe), '--ros-args', '--params-file', str(config_path(f'{exe}.yaml'))]
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    return args


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:          # pragma: no cover - a foreign group reused the id
        return False


def _tail(path: Path, n: int = 30) -> str:
    try:
        return '\n'.join(path.read_text(errors='replace').splitlines()[-n:])
    except OSError:
        return ''


def test_three_processes_run_a_slice_and_stop_cleanly(tmp_path, domain_id):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0')
    specs = {
        'ecms_controller': _cmd('ecms_controller', {'strategy': 'aecms_style'}),
        'style_recognizer': _cmd('style_recognizer', {'wait_for_nodes': 'ecms_controller'}),
        'plant_sim': _cmd('plant_sim', {'t_end': T_END, 'wait_for_nodes': 'ecms_controller,style_recognizer',
                                        'progress_every_s': 10.0, 'command_timeout_s': 20.0,
                                        'start_timeout_s': 40.0}),
    }
    for args in specs.values():
        assert Path(args[0]).is_file() and os.access(args[0], os.X_OK), f'{args[0]}: not installed'
    procs: dict[str, subprocess.Popen] = {}
    logs = {name: tmp_path / f'{name}.log' for name in specs}
    t0 = time.monotonic()
    try:
        for name, args in specs.items():
            with open(logs[name], 'w') as fh:
                procs[name] = subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL, stdout=fh,
                                               stderr=subprocess.STDOUT, start_new_session=True)
        plant = procs['plant_sim']
        try:      # on progress (issue 14 case 10): the plant's log grows as it starts and steps
            rc = wait_process(plant, START_AND_RUN_TIMEOUT, 'plant_sim to finish',
                              progress=lambda: logs['plant_sim'].stat().st_size)
        except TimeoutError as exc:
            raise AssertionError(f'{exc}; log:\n{_tail(logs["plant_sim"])}') from None
        run_wall = time.monotonic() - t0
        text = logs['plant_sim'].read_text(errors='replace')
        assert rc == 0, f'plant_sim exit {rc}; log:\n{_tail(logs["plant_sim"])}'
        assert f'stepped {N_STEPS} steps' in text and 'cycle done' in text, text
        for name in ('ecms_controller', 'style_recognizer'):
            assert procs[name].poll() is None, f'{name} exited early ({procs[name].poll()}):\n{_tail(logs[name])}'
            procs[name].send_signal(signal.SIGINT)
        t_sig = time.monotonic()
        for name in ('ecms_controller', 'style_recognizer'):
            try:
                code = procs[name].wait(timeout=max(0.1, t_sig + STOP_TIMEOUT - time.monotonic()))
            except subprocess.TimeoutExpired:
                raise AssertionError(f'{name} did not stop within {STOP_TIMEOUT:.0f} s of SIGINT:\n'
                                     f'{_tail(logs[name])}') from None
            assert code == 0, f'{name} exit {code} on SIGINT:\n{_tail(logs[name])}'
        stop_wall = time.monotonic() - t_sig
        for name, p in procs.items():
            log = logs[name].read_text(errors='replace')
            assert 'Traceback' not in log and '[ERROR]' not in log, f'{name}:\n{log[-3000:]}'
        # nothing left: every child reaped and no member of their process groups alive
        assert all(p.poll() is not None for p in procs.values())
        assert [n for n, p in procs.items() if _group_alive(p.pid)] == []
        print(f'processes: plant done after {run_wall:.1f} s wall, others stopped {stop_wall:.1f} s after SIGINT')
    finally:
        for p in procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for p in procs.values():
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:      # pragma: no cover
                pass
