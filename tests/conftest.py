"""Test harness: DDS isolation per session, helpers to wait on conditions, process-leak checks.

* Every test session gets its own ROS_DOMAIN_ID and discovery stays on this machine
  (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), set before anything imports rclpy. The domain is the
  first one in 10..159, from an offset given by the pid, that has no Fast DDS port in /dev/shm
  (``dds_profile.fresh_domain_id``): a pid alone once put a session on the domain of a run going on
  beside it, whose vertices then answered this session's bridge.
* ``wait_for(cond, timeout)`` polls on a steady clock: no bare sleeps in tests.
* Integration tests are marked ``integration`` and start real processes through the launcher.
* SIGINT is not ignored in the processes the tests start. A shell without job control that runs the
  suite in the background (``make test &`` in a script) ignores it for the suite, and every process
  inherits that: a SIGINT that comes before a process has installed its own handler (a Ctrl-C test
  while Python is still importing) is then lost instead of stopping it. In one such run
  (2026-12-14) 4 Ctrl-C tests failed that pass in the foreground.
* The session's temp files go to its own pytest dir; at its end, the Fast DDS SHM files that no
  process uses any more (left by the processes the tests kill) are removed.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
from oddchain_nodes.dds_profile import fresh_domain_id  # noqa: E402 (pure: no rclpy)
import native_stacks  # noqa: E402 (this dir is on sys.path)
from native_stacks import abort_for_python_stacks, gdb_stacks, stat_fields, telling_lines  # noqa: E402

os.environ['ROS_DOMAIN_ID'] = str(fresh_domain_id(10, 159, start=10 + os.getpid() % 150))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:     # handled, not ignored: children get the default
    signal.signal(signal.SIGINT, signal.default_int_handler)


#: A test still running this long after its setup began (setup, call and teardown) is ended by the
#: session's watchdog (tests/watchdog.py), with every native stack of pytest and of what it started;
#: make test's longest test takes ~80 s here. ``long`` tests (make test-long) get LONG_TEST_TIME_LIMIT_S.
#: ODDCHAIN_TEST_TIME_LIMIT_S sets both (test_conftest's check of the watchdog itself).
TEST_TIME_LIMIT_S = float(os.environ.get('ODDCHAIN_TEST_TIME_LIMIT_S', 600))
LONG_TEST_TIME_LIMIT_S = float(os.environ.get('ODDCHAIN_TEST_TIME_LIMIT_S', 3600))


def pytest_configure(config):
    """Start the watchdog, with pytest's real stderr (not a test's captured one)."""
    capture = config.pluginmanager.getplugin('capturemanager')
    with capture.global_and_fixture_disabled():
        config.oddchain_watchdog = subprocess.Popen([sys.executable, str(Path(__file__).with_name('watchdog.py'))],
                                                    stdin=subprocess.PIPE, start_new_session=True)


def pytest_unconfigure(config):
    dog = getattr(config, 'oddchain_watchdog', None)
    if dog is not None:
        dog.stdin.close()                       # EOF: it ends
        try:
            dog.wait(timeout=30)
        except subprocess.TimeoutExpired:       # busy with gdb: its report is in its file
            dog.kill()
            dog.wait()


def _tell_watchdog(config, line: str) -> None:
    dog = getattr(config, 'oddchain_watchdog', None)
    if dog is not None and dog.poll() is None:
        dog.stdin.write(line.encode() + b'\n')
        dog.stdin.flush()


def _watchdog_report(item) -> Path:
    name = re.sub(r'[^A-Za-z0-9_.-]+', '_', item.nodeid)[-150:]
    return item.config._tmp_path_factory.getbasetemp() / f'watchdog-{name}.txt'


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    limit = LONG_TEST_TIME_LIMIT_S if item.get_closest_marker('long') else TEST_TIME_LIMIT_S
    _tell_watchdog(item.config, f'start {limit} {_watchdog_report(item)} {item.nodeid}')
    try:
        return (yield)
    finally:
        _tell_watchdog(item.config, 'end')


_WATCHDOG_SAID = pytest.StashKey[bool]()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A test the watchdog stopped fails, whatever it did after, with the watchdog's report."""
    rep = yield
    path = _watchdog_report(item)
    if path.is_file() and not item.stash.get(_WATCHDOG_SAID, False):    # in the phase it stopped
        item.stash[_WATCHDOG_SAID] = True
        rep.outcome = 'failed'
        rep.sections.append(('watchdog: native stacks', path.read_text()[-30000:]))
        if not rep.longrepr:
            rep.longrepr = f'ran past its time limit; the watchdog killed the processes it had started ({path})'
    return rep


#: Environment that every process a test starts inherits and that decides how its DDS works: a test
#: that leaves one set changes every later test's processes. One did (2026-12-17: a Fast DDS profile
#: left in FASTDDS_DEFAULT_PROFILES_FILE gave every later process 1024-descriptor SHM ports, and 5
#: tests failed far from the cause).
DDS_ENVIRONMENT = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_STATIC_PEERS',
                   'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION')


@pytest.fixture(autouse=True)
def dds_environment_unchanged():
    """Each test leaves the DDS environment of the session as it found it."""
    before = {k: os.environ.get(k) for k in DDS_ENVIRONMENT}
    yield
    after = {k: os.environ.get(k) for k in DDS_ENVIRONMENT}
    changed = {k: (before[k], after[k]) for k in DDS_ENVIRONMENT if before[k] != after[k]}
    for k, (old, _new) in changed.items():         # put back, so that one leak fails one test only
        if old is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = old
    assert not changed, f'the test left the DDS environment changed (before, after): {changed}'


@pytest.fixture(scope='session', autouse=True)
def session_temp_dir(tmp_path_factory):
    """The temp dir of this session (pytest keeps the last 3 sessions'): runs' work dirs go there.
    At the end, the Fast DDS SHM files no process uses any more are removed (SIGKILL tests leave them)."""
    d = tmp_path_factory.mktemp('tmp')
    saved = tempfile.tempdir, os.environ.get('TMPDIR')
    tempfile.tempdir = str(d)
    os.environ['TMPDIR'] = str(d)            # and in the processes the tests start
    yield d
    # Fast DDS files that the session's SIGKILLed processes left in /dev/shm (ports, segments)
    from oddchain_nodes.dds_profile import remove_stale_shm
    remove_stale_shm()
    tempfile.tempdir = saved[0]
    if saved[1] is None:
        os.environ.pop('TMPDIR', None)
    else:
        os.environ['TMPDIR'] = saved[1]


def wait_for(condition, timeout: float, interval: float = 0.02, what: str = 'condition'):
    """Poll ``condition`` until it returns a truthy value; fail the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout} s waiting for {what}')
        time.sleep(interval)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    f = stat_fields(pid)       # a zombie is dead for our purposes
    return bool(f) and f[0] != 'Z'


children = native_stacks.children     # the processes whose parent is a pid (the tests import it from here)


def cpu_ticks(pid: int) -> int:
    """CPU time a process has used (user + system) [clock ticks, 1/100 s]; 0 if it is gone."""
    f = stat_fields(pid)
    return int(f[11]) + int(f[12]) if f else 0


def on_both_cores(func, items) -> list:
    """``[func(x) for x in items]`` in two forked worker processes (a pure CPU-bound test's independent
    runs, on the machine's 2 cores); ``func`` must be a module-level function."""
    import multiprocessing
    with multiprocessing.get_context('fork').Pool(2) as pool:
        return pool.map(func, items)


def assert_no_leftovers(pids):
    left = [p for p in pids if pid_alive(p)]
    assert not left, f'processes left behind: {left}'


def reap(*procs) -> None:
    """Kill (SIGKILL) and wait for the processes of ``procs`` (``subprocess.Popen``; None: not
    started) that are still running: what a test that failed midway started, so none is left behind."""
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.wait()


def where_stuck(pid: int) -> str:
    """Where a process that should have ended is stuck, and then ends it: every thread's native stack
    (gdb, where this machine has it: the Fast DDS or rcl call each waits in), then SIGABRT, on which a
    process started through tools/in-env (PYTHONFAULTHANDLER) writes its Python stacks to its stderr
    and dies. Returns the telling lines of gdb's output and the file with the whole of it (in the
    session's temp dir). Twice (2026-12-24) an ``oddchain record`` hung before making its file, past
    its --timeout, saying nothing."""
    text = gdb_stacks(pid)
    full = Path(tempfile.gettempdir()) / f'stuck-{pid}.gdb.txt'
    full.write_text(text)
    abort_for_python_stacks(pid)
    return telling_lines(text) + f'\n(all of gdb\'s output: {full})'


def oddchain(*args: str, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the ./oddchain CLI as a user would. Still running after ``timeout`` s, it fails the test
    with where it was (:func:`where_stuck`: its native and Python stacks) and what it had said."""
    e = dict(os.environ)
    e.update(env or {})
    p = subprocess.Popen([str(ROOT / 'oddchain'), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=e)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        stacks = where_stuck(p.pid)
        try:
            out, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:         # its children hold its pipes: what it said is lost
            p.kill()
            p.wait()
            out, err = '', '(not read: the pipes stayed open after it was aborted)'
        pytest.fail(f'oddchain {" ".join(args)} was still running after {timeout} s.\nIts stderr, with '
                    f'its Python stacks after SIGABRT:\n{err[-8000:]}\nIts native stacks:\n{stacks}')
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.fixture
def domain_id() -> int:
    return int(os.environ['ROS_DOMAIN_ID'])


@pytest.fixture
def context():
    """An rclpy context of its own, for nodes created in the test's process (rclpy is imported here,
    after ROS_DOMAIN_ID is set above)."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
