"""launcher.teardown_limit: a process of ours whose DDS teardown hangs (Fast DDS can deadlock while a
participant is destroyed during discovery: a make test of 2026-12-25 had ``oddchain kick`` stuck for
good in ``rcl_node_fini``) exits anyway, with its stacks; one whose teardown ends in time goes on."""
from __future__ import annotations

import subprocess
import sys
import time

PROGRAM = """
import ctypes, sys, time
from oddchain_nodes.launcher import teardown_limit
with teardown_limit(float(sys.argv[1])):
    # stuck in native code with the GIL held, as in a stuck rclpy call: no Python thread could act
    ctypes.PyDLL('libc.so.6').sleep(int(sys.argv[2]))
time.sleep(float(sys.argv[3]))          # after the block: the watch is off
print('went on', flush=True)
"""


def _run(limit: float, stuck_s: int, after_s: float):
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, '-c', PROGRAM, str(limit), str(stuck_s), str(after_s)],
                       capture_output=True, text=True, timeout=120)
    return p, time.monotonic() - t0


def test_a_teardown_stuck_past_its_limit_exits_with_its_stacks():
    p, took = _run(1.0, 60, 0.0)
    assert p.returncode == 1 and 'went on' not in p.stdout, (p.returncode, p.stdout, p.stderr)
    assert 'Timeout (0:00:01)!' in p.stderr and 'line 6 in <module>' in p.stderr, p.stderr
    assert took < 30, took                    # not the 60 s it was stuck for


def test_a_teardown_that_ends_in_time_disarms_the_watch():
    p, _took = _run(0.5, 0, 1.5)
    assert p.returncode == 0 and p.stdout.strip() == 'went on' and 'Timeout' not in p.stderr, p.stderr
