"""Starting a program the way a user's terminal does, for tests that send it the user's Ctrl-C."""
from __future__ import annotations

import sys


def sigint_default(cmd: list[str]) -> list[str]:
    """``cmd`` run with SIGINT at its default disposition: a process started in the background by a non-interactive
    shell (a CI runner, nohup, ``cmd &`` in a script) has SIGINT ignored, its children inherit that, and Python then
    installs no KeyboardInterrupt handler -- the program would never see the Ctrl-C a test sends it (seen: hev-run
    ran on to the end of its cycle in a suite started with ``&``)."""
    return [sys.executable, '-c', 'import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); '
            'os.execv(sys.argv[1], sys.argv[1:])', *cmd]
