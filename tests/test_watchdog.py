"""The session's watchdog (tests/watchdog.py, started by conftest.py) on a pytest session of its own:
a test past its time limit fails with the native stacks of what it ran, and the session goes on; a
pytest stuck in the test itself is aborted with its Python stacks, and nothing is left running."""
from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest import ROOT, children, wait_for
from native_stacks import command_line

TESTS = '''
import subprocess, time

def test_waits_for_a_child():
    subprocess.run(['sleep', '1000'])

def test_after_it():
    pass

def test_stuck_in_itself():
    time.sleep(1000)
'''


def _session(tmp_path, *select: str) -> subprocess.CompletedProcess:
    """pytest on TESTS with tests/conftest.py as a plugin and a time limit of 4 s."""
    (tmp_path / 'test_hangs.py').write_text(TESTS)
    env = {**os.environ, 'ODDCHAIN_TEST_TIME_LIMIT_S': '4', 'PYTHONPATH': f'{ROOT / "tests"}:{os.environ.get("PYTHONPATH", "")}'}
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'conftest', '-p', 'no:cacheprovider',
                           '--rootdir', str(tmp_path), '--basetemp', str(tmp_path / 'base'),
                           *(f'{tmp_path / "test_hangs.py"}::{name}' for name in select)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)


def _left_running() -> list[int]:
    """Processes of the inner session still running: its watchdog, its test's sleep (this session's own
    watchdog, a child of this process, aside)."""
    ours = set(children(os.getpid()))
    return [int(d) for d in os.listdir('/proc') if d.isdigit() and int(d) not in ours
            and ('tests/watchdog.py' in (cmd := command_line(d)) or cmd.startswith('sleep 1000'))]


def test_a_test_past_its_time_fails_with_the_stacks_of_what_it_started_and_the_session_goes_on(tmp_path):
    t0 = time.monotonic()
    out = _session(tmp_path, 'test_waits_for_a_child', 'test_after_it')
    said = out.stdout + out.stderr
    assert out.returncode == 1 and '1 failed, 1 passed' in out.stdout, said[-4000:]
    assert 'test_waits_for_a_child still running after 4 s' in out.stderr, said[-4000:]
    assert 'sleep 1000' in out.stderr, said[-4000:]             # its child, by name, with its stacks
    assert 'watchdog: native stacks' in out.stdout and 'nanosleep' in out.stdout, out.stdout[-4000:]
    assert time.monotonic() - t0 < 200
    wait_for(lambda: not _left_running(), 10, what='the inner session\'s processes to end')


def test_a_pytest_stuck_in_a_test_is_aborted_with_its_python_stacks(tmp_path):
    out = _session(tmp_path, 'test_stuck_in_itself', 'test_after_it')
    assert out.returncode == -6, (out.returncode, out.stderr[-4000:])
    assert 'pytest itself is stuck; SIGABRT' in out.stderr, out.stderr[-4000:]
    assert 'Fatal Python error: Aborted' in out.stderr and 'in test_stuck_in_itself' in out.stderr, out.stderr[-4000:]
    wait_for(lambda: not _left_running(), 10, what='the inner session\'s processes to end')
