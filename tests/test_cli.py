"""The command line as a user meets it: help, usage errors, bad input."""
import pytest

from conftest import ROOT, oddchain

SUBCOMMANDS = ('run', 'analyze', 'replay', 'track', 'sweep', 'bench', 'report', 'stability', 'scenario', 'clean-shm')


def test_help_lists_every_subcommand():
    r = oddchain('--help')
    assert r.returncode == 0
    for sub in SUBCOMMANDS:
        assert sub in r.stdout


def test_every_subcommand_has_help():
    for sub in SUBCOMMANDS:
        r = oddchain(sub, '--help')
        assert r.returncode == 0, (sub, r.stderr)
        assert 'usage: oddchain ' + sub in r.stdout


def test_a_process_that_crashes_writes_its_python_stack_to_its_stderr():
    """tools/in-env (every command, node and test runs in it) sets PYTHONFAULTHANDLER: a process that
    crashes (SIGSEGV here) writes where it was to stderr, a node's log under a launch. A CI run
    (2026-12-24) had an `oddchain vertex 1` end with SIGSEGV and nothing on its stderr."""
    import os
    import subprocess
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONFAULTHANDLER'}
    r = subprocess.run([str(ROOT / 'tools' / 'in-env'), 'python', '-c',
                        'import ctypes\n\ndef crashes():\n    ctypes.string_at(0)\n\ncrashes()'],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == -11 and 'Fatal Python error: Segmentation fault' in r.stderr, r.stderr
    assert 'in crashes' in r.stderr, r.stderr


@pytest.mark.integration
def test_a_command_still_running_past_its_time_fails_its_test_with_where_it_was(tmp_path):
    """conftest.oddchain: a command still running after its time (here an `oddchain record` given 6 s
    that waits up to 60 s for a run, on the session's domain with none) fails the test with its Python
    stacks (SIGABRT under PYTHONFAULTHANDLER) and, where this machine has gdb, each thread's native
    stack (conftest.where_stuck). Two hung recorders said nothing of where they were (2026-12-24)."""
    import shutil
    with pytest.raises(pytest.fail.Exception) as failed:
        oddchain('record', str(tmp_path / 'x.mcap'), '--timeout', '60', timeout=6)
    said = str(failed.value)
    assert 'was still running after 6 s' in said and 'Fatal Python error: Aborted' in said, said
    assert 'in _spin_until' in said, said                     # where live.record waits for a run
    if shutil.which('gdb'):
        # every thread's native stack: the main thread's (its header; its frames are wherever gdb found
        # it, in rcl_wait or, a CI run of 2026-12-25, between two waits in Python's eval loop) and
        # rmw_fastrtps's graph listener thread, which always waits natively in __rmw_wait
        assert 'Thread 1 (' in said and 'rmw_fastrtps_shared_cpp::__rmw_wait' in said, said


def test_output_piped_into_a_reader_that_has_gone_ends_quietly_with_sigpipes_code(tmp_path):
    """`oddchain run ... --json | head -c 0`: the reader closed its end before the command printed. No
    BrokenPipeError traceback; exit 141 (128 + SIGPIPE), as a shell command killed by SIGPIPE."""
    import subprocess
    p = subprocess.Popen([str(ROOT / 'oddchain'), 'run', 'truss', '--transport', 'local', '--duration', '0.5',
                          '--json'], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                  # gone before the summary is printed
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141, err
    assert 'Traceback' not in err and 'BrokenPipeError' not in err, err


def test_run_plots_draws_analyzes_figures_from_a_recording_it_removes_after(tmp_path):
    """`run --plots DIR` without --record: the figures of `analyze --plots`, from a temporary recording
    that is gone afterwards (TMPDIR is the test's own, so what is left there is the run's)."""
    import json
    tmp = tmp_path / 'tmp'
    tmp.mkdir()
    r = oddchain('run', 'buckled-chain', '--transport', 'local', '--duration', '3', '--json', '--plots',
                 str(tmp_path / 'figs'), env={'TMPDIR': str(tmp)})
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert 'recording' not in out and [p.split('/')[-1] for p in out['plots']] == [
        'com_spectrum.png', 'modes.png', 'phase_portrait.png', 'kymograph_angles.png', 'kymograph_torques.png',
        'locomotion.png']
    assert all((tmp_path / 'figs' / p.split('/')[-1]).stat().st_size > 5000 for p in out['plots'])
    assert not list(tmp.iterdir())
    r = oddchain('run', 'truss', '--transport', 'local', '--plots', str(ROOT / 'README.md'))
    assert r.returncode == 1 and "--plots = " in r.stderr and 'is a file, not a folder' in r.stderr, r.stderr


def test_unknown_subcommand_and_option_exit_2():
    r = oddchain('frobnicate')
    assert r.returncode == 2 and 'invalid choice' in r.stderr
    r = oddchain('run', 'truss', '--no-such-option')
    assert r.returncode == 2 and 'unrecognized arguments' in r.stderr


def test_bad_parameter_names_field_value_and_range():
    r = oddchain('run', 'truss', '--transport', 'local', '--set', 'hinge_damping=-1')
    assert r.returncode == 1
    line = r.stderr.strip().splitlines()[-1]
    assert 'hinge_damping' in line and '-1' in line and '>= 0' in line
    r = oddchain('run', 'truss', '--transport', 'local', '--set', 'no_such_field=3')
    assert r.returncode == 1 and 'no_such_field' in r.stderr and 'unknown parameter' in r.stderr
    assert 'did you mean' not in r.stderr
    r = oddchain('run', 'walker', '--transport', 'local', '--set', 'frcition_coefficient=0.2')   # a typo
    assert r.returncode == 1 and 'unknown parameter; did you mean friction_coefficient?' in r.stderr, r.stderr


def test_a_static_truss_says_how_it_rests_and_only_the_4_vertex_truss_gets_the_papers_threshold():
    """Below its onset the truss rests buckled (theta_S), and polarised (theta_A) once ko != 0, the
    sign of theta_A following the sign of ko; the paper's ko_c/B is the 4-vertex truss's, so a truss of
    another length is not set beside it as if it were."""
    import json
    rest = {}
    for ko in ('0', '0.004', '-0.004'):
        r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--set', f'ko={ko}', '--json')
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out['snapping'] is False and out['paper_ko_c_over_b'] == pytest.approx(0.2236, abs=1e-4)
        rest[ko] = out
    assert abs(rest['0']['theta_a_mean_rad']) < 1e-9 < rest['0']['theta_s_mean_rad']
    a_plus, a_minus = rest['0.004']['theta_a_mean_rad'], rest['-0.004']['theta_a_mean_rad']
    assert abs(a_plus) > 0.05 and a_plus == pytest.approx(-a_minus, rel=1e-6)
    r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--set', 'ko=0.004')
    line = r.stdout.strip().splitlines()[-1]
    assert line.startswith(f'  -> static (theta_S {rest["0.004"]["theta_s_mean_rad"]:+.3f} rad, '
                           f'theta_A {a_plus:+.3f} rad) at ko/B = 0.200; paper: snapping above'), line
    r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--set', 'n_vertices=6', '--json')
    assert r.returncode == 0 and 'paper_ko_c_over_b' not in json.loads(r.stdout)
    r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--set', 'n_vertices=6')
    assert "is the 4-vertex truss's threshold, not that of 6 vertices" in r.stdout.strip().splitlines()[-1]


def test_second_bootstrap_installs_and_builds_nothing():
    import subprocess
    import sys
    from conftest import ROOT
    stamp_files = sorted((ROOT / '.stamps').glob('*'))
    before = {p: p.stat().st_mtime_ns for p in stamp_files}
    install = (ROOT / 'ros_ws' / 'install' / 'oddchain_msgs').stat().st_mtime_ns
    r = subprocess.run([sys.executable, str(ROOT / 'tools' / 'bootstrap.py')], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout == '' and r.stderr == '', r.stderr
    assert {p: p.stat().st_mtime_ns for p in stamp_files} == before
    assert (ROOT / 'ros_ws' / 'install' / 'oddchain_msgs').stat().st_mtime_ns == install


def _ctrl_c_when(args: list, ready, what: str, interval: float = 0.02) -> tuple:
    """``./oddchain ARGS`` in a session of its own, Ctrl-C'd (SIGINT to the session, as a terminal
    does) once ``ready(pid)``: (its exit status, its stderr). Killed if it outlives the test."""
    import os
    import signal
    import subprocess
    from conftest import ROOT, wait_for
    p = subprocess.Popen([str(ROOT / 'oddchain'), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        wait_for(lambda: ready(p.pid) or p.poll() is not None, 120, interval=interval, what=what)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode, err


def test_ctrl_c_on_a_local_run_exits_130_without_a_traceback(tmp_path):
    """Ctrl-C lands inside a compiled kernel most of the time; numba's dispatcher then used to turn it
    into a SystemError (a traceback, exit 1) in about half the tries. Four tries, at different times."""
    from conftest import cpu_ticks
    for cpu in (220, 250, 280, 310):            # [1/100 s] of CPU: imports and kernels done, ticking
        rc, err = _ctrl_c_when(['run', 'crawler', '--transport', 'local', '--duration', '5000'],
                               lambda pid: cpu_ticks(pid) > cpu, 'the run to tick')
        assert rc == 130 and 'Traceback' not in err, (cpu, err[-2000:])
        assert err.strip().splitlines()[-1] == 'oddchain run: interrupted (SIGINT)', err[-500:]


def test_a_handled_interrupt_keeps_the_status_of_a_command_run_with_dash_m(tmp_path):
    """CPython ends a ``python -m`` program with SIGINT after its exit, whatever status it gave, once a
    KeyboardInterrupt has passed through an ``exec``/``eval`` of a string, even one caught later
    (``./oddchain`` runs ``python -m oddchain_nodes``, and the nodes run with ``-m`` too; scipy's imports
    exec strings). Every process of ours ends through launcher.end_process, whose string eval
    (forget_interrupt) keeps the status."""
    import subprocess
    from conftest import ROOT
    (tmp_path / 'interrupted.py').write_text(
        'import sys\n'
        'from oddchain_nodes.launcher import end_process\n'
        'try:\n'
        '    exec("raise KeyboardInterrupt")\n'
        'except KeyboardInterrupt:\n'
        '    if sys.argv[1] == "forget":\n'
        '        end_process()\n'
        'sys.exit(130)\n')
    codes = {how: subprocess.run([str(ROOT / 'tools' / 'in-env'), 'python', '-m', 'interrupted', how], cwd=tmp_path,
                                 capture_output=True, text=True).returncode for how in ('keep', 'forget')}
    assert codes == {'keep': -2, 'forget': 130}, codes


def _maps(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/maps') as f:
            return f.read()
    except OSError:
        return ''


@pytest.mark.parametrize('library', ['_multiarray_umath', 'scipy', '_rclpy_pybind11'])
def test_ctrl_c_while_a_command_loads_its_modules_exits_130_in_one_line(library):
    """A Ctrl-C while ``oddchain run`` is still importing (the moment ``library`` is mapped into the
    process): one line and status 130, not the import's traceback (``__main__.py``; the console
    script imported the command's modules before any code of ours ran)."""
    rc, err = _ctrl_c_when(['run', 'truss', '--duration', '5'], lambda pid: library in _maps(pid),
                           f'{library} to be loaded', interval=0.002)
    assert rc == 130 and 'Traceback' not in err, err[-2000:]
    assert err.strip().splitlines()[-1] in ('oddchain run: interrupted (SIGINT)', 'oddchain: interrupted (SIGINT)',
                                            'oddchain: interrupted (SIGINT) while starting'), err[-500:]


def test_bootstrap_asks_the_python_it_runs_in_for_its_version_without_starting_it_again(monkeypatch):
    """Every command runs tools/bootstrap.py first: where PYTHON is the interpreter running it, its
    version comes from sys.version_info (no subprocess); another PYTHON is asked in one, and refused
    by name where it cannot run."""
    import importlib.util
    import subprocess
    import sys
    from conftest import ROOT
    spec = importlib.util.spec_from_file_location('oddchain_bootstrap', ROOT / 'tools' / 'bootstrap.py')
    bootstrap = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, 'oddchain_bootstrap', bootstrap)      # its dataclasses look it up
    spec.loader.exec_module(bootstrap)
    monkeypatch.setenv('PYTHON', sys.executable)
    started = []
    real_run = subprocess.run
    monkeypatch.setattr(bootstrap.subprocess, 'run', lambda *a, **k: started.append(a) or real_run(*a, **k))
    assert bootstrap._python() == (sys.executable, f'{sys.version_info[0]}.{sys.version_info[1]}')
    assert started == []
    monkeypatch.setenv('PYTHON', 'no-such-python-here')
    with pytest.raises(bootstrap.BootstrapError, match='PYTHON=no-such-python-here cannot be run'):
        bootstrap._python()
    assert len(started) == 1
