"""User controllers (sim_bridge/controller.py): loaded the same way in the local run and in every vertex
process, called once per tick, their torques saturated, their failures named."""
from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_no_leftovers, oddchain
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from sim_bridge.controller import ControllerError, VertexInfo, check, vertex_law
from sim_bridge.physics import ParameterError

DELAYED = 'oddchain_nodes.controllers.delayed_odd:DelayedOdd'
LOCKSTEP_ANGLE_TOL = 1e-9        # rad: as tests/test_dds.py (lockstep DDS == local)

#: A test controller: the paper's law written again, each call's tick logged per vertex (controller_args
#: log_dir), a torque of ``scale`` times it, and a failure at vertex ``fail_vertex`` from ``fail_tick`` on.
LAWS = textwrap.dedent('''
    import os

    def odd(vertex, log_dir='', scale=1.0, fail_vertex=-1, fail_tick=-1, nan_tick=-1):
        log = open(os.path.join(log_dir, f'v{vertex.index:02d}.ticks'), 'a') if log_dir else None

        def law(inp):
            if log is not None:
                log.write(f'{inp.tick}\\n')
                log.flush()
            if vertex.index == fail_vertex and inp.tick >= fail_tick:
                raise ZeroDivisionError('the test asked for it')
            if inp.tick == nan_tick:
                return float('nan')
            return scale * (inp.ko * (inp.dtheta_next - inp.dtheta_prev) + inp.digital_stiffness * inp.dtheta_self)
        return law

    def not_a_law(vertex):
        return 42
''')


@pytest.fixture
def laws(tmp_path) -> Path:
    path = tmp_path / 'laws.py'
    path.write_text(LAWS)
    return path


def _ticks(log_dir: Path) -> dict[int, list[int]]:
    return {int(p.stem[1:]): [int(x) for x in p.read_text().split()] for p in sorted(log_dir.glob('v*.ticks'))}


def test_a_user_law_equal_to_the_papers_reproduces_the_default_run_and_runs_once_per_tick(laws, tmp_path):
    log_dir = tmp_path / 'calls'
    log_dir.mkdir()
    over = {'duration': '2', 'disabled_vertices': '[2]'}
    default = run_local(load('truss', over))
    user = run_local(load('truss', {**over, 'controller': f'{laws}:odd',
                                    'controller_args': json.dumps({'log_dir': str(log_dir)})}))
    assert user.error is None
    assert np.array_equal(np.array(user.recording.dtheta), np.array(default.recording.dtheta))
    assert np.array_equal(np.array(user.recording.torques), np.array(default.recording.torques))
    calls = _ticks(log_dir)
    # The truss's end vertices are measured against the clamp bar, so every vertex has a hinge; vertex 2's
    # motor is off and its law is never called.
    hinged = [i for i, h in enumerate(user.has_hinge) if h and i != 2]
    assert sorted(calls) == hinged and hinged
    assert all(calls[i] == list(range(200)) for i in hinged), {i: len(c) for i, c in calls.items()}


def test_the_motor_saturates_whatever_the_law_asks(laws):
    user = run_local(load('truss', {'duration': '1', 'controller': f'{laws}:odd',
                                    'controller_args': '{scale: 1000.0}'}))
    tq = np.abs(np.array(user.recording.torques))
    tau_max = load('truss').chain.tau_max
    assert tq.max() == pytest.approx(tau_max) and (tq <= tau_max).all()


def test_a_delay_changes_the_run_and_zero_delay_is_the_papers_law():
    base = {'duration': '4'}
    default = run_local(load('truss', base))
    zero = run_local(load('truss', {**base, 'controller': DELAYED, 'controller_args': '{delay_ticks: 0}'}))
    five = run_local(load('truss', {**base, 'controller': DELAYED, 'controller_args': '{delay_ticks: 5}'}))
    assert np.array_equal(np.array(zero.recording.dtheta), np.array(default.recording.dtheta))
    assert not np.allclose(np.array(five.recording.dtheta), np.array(default.recording.dtheta), atol=1e-3)
    assert np.all(np.array(five.recording.torques)[:5] == 0.0)      # no angles 5 ticks old yet


MAXWELL = 'oddchain_nodes.controllers.maxwell_arm:MaxwellArm'


def test_a_maxwell_arm_relaxes_a_held_bend_and_is_a_stiffness_when_it_never_relaxes():
    """The example Maxwell arm: a bend held from tick 0 meets stiffness * bend * exp(-t / tau) (exact per
    tick); a zero arm is the paper's law bit for bit; an arm that never relaxes is a digital stiffness of
    the same sign (the paper's tension convention, which a first scratch law of ours had backwards)."""
    from oddchain_nodes.controllers.maxwell_arm import MaxwellArm
    from sim_bridge.controller import ControlInput
    from sim_bridge.torque_law import odd_torque
    arm = MaxwellArm(VertexInfo(1, 3, 0.01), stiffness=2e-3, relaxation_time=0.5, odd_max=0.012)
    got = [arm(ControlInput(k, 0.01 * k, 0.0, 0.1, 0.0, 0.0, 0.012, 0.0)) for k in range(200)]
    assert np.allclose(got, 2e-3 * 0.1 * np.exp(-0.01 * np.arange(200) / 0.5), rtol=1e-12, atol=0)
    # Straightened at once: the odd part saturates at odd_max alone, the arm pulls back from q.
    q = 0.1 * (1 - np.exp(-4.0))
    assert arm(ControlInput(200, 2.0, -1.0, 0.0, 1.0, 0.05, 0.012, 0.0)) == pytest.approx(0.012 - 2e-3 * q, rel=1e-12)
    base = {'duration': '4'}
    default = run_local(load('truss', base))
    zero = run_local(load('truss', {**base, 'controller': MAXWELL, 'controller_args': '{stiffness: 0.0}'}))
    assert np.array_equal(np.array(zero.recording.dtheta), np.array(default.recording.dtheta))
    # An arm that never relaxes is the paper's digital stiffness, sign included (compared law to law:
    # in a run, a 1e-15 difference of torque flips an encoder count sooner or later).
    held = MaxwellArm(VertexInfo(1, 3, 0.01), stiffness=2e-3, relaxation_time=1e12)
    rng = np.random.default_rng(3)
    for k, (p, o, n) in enumerate(rng.uniform(-0.5, 0.5, (300, 3))):
        paper, _ = odd_torque(p, o, n, 4e-3, 1.0, 2e-3)
        assert held(ControlInput(k, 0.01 * k, p, o, n, 4e-3, 1.0, 0.0)) == pytest.approx(paper, rel=1e-9, abs=1e-15)
    with pytest.raises(ControllerError, match='relaxation_time'):
        vertex_law(MAXWELL, {'relaxation_time': 0.0}, VertexInfo(0, 3, 0.01))

def test_a_failing_law_stops_the_local_run_and_keeps_its_ticks(laws):
    res = run_local(load('truss', {'duration': '2', 'controller': f'{laws}:odd',
                                   'controller_args': '{fail_vertex: 1, fail_tick: 30}'}))
    assert res.summary['ticks'] == 30 and len(res.recording.t) == 30
    assert 'raised at vertex 1, tick 30: ZeroDivisionError: the test asked for it' in res.error
    res = run_local(load('truss', {'duration': '2', 'controller': f'{laws}:odd', 'controller_args': '{nan_tick: 7}'}))
    assert res.summary['ticks'] == 7 and 'returned nan at vertex 0, tick 7: a torque must be a finite number' in res.error


@pytest.mark.parametrize('spec, args, message', [
    ('missing.py:odd', {}, 'no such file'),
    ('LAWS:nothing', {}, "has no callable 'nothing'"),
    ('LAWS:odd', {'no_such_arg': 1}, "unexpected keyword argument 'no_such_arg'"),
    ('LAWS:not_a_law', {}, 'expected a callable law'),
    ('no_such_package.mod:f', {}, 'cannot import no_such_package.mod'),
    (DELAYED, {'delay_ticks': -1}, 'delay_ticks = -1 is not allowed'),
])
def test_a_controller_that_cannot_be_built_is_refused_before_the_run(laws, spec, args, message):
    spec = spec.replace('LAWS', str(laws))
    with pytest.raises(ControllerError, match=message):
        check(spec, args, 4, 0.01)


@pytest.mark.parametrize('over, message', [
    ({'controller': 'laws.py'}, "'FILE.py:NAME' or 'package.module:NAME'"),
    ({'controller': 'a b:c'}, 'neither a .py file nor a dotted module name'),
    ({'controller_args': '{a: 1}'}, 'not allowed without a controller'),
    ({'controller': DELAYED, 'controller_args': '{a: {b: 1}}'}, 'controller_args.a'),
    ({'controller': DELAYED, 'controller_args': '[1, 2]'}, 'controller_args'),
])
def test_bad_controller_fields_are_refused_with_the_field(over, message):
    with pytest.raises(ParameterError, match=message):
        load('truss', over)


def test_a_controller_file_is_found_beside_its_scenario_or_in_the_current_directory(laws, tmp_path, monkeypatch):
    scn_file = tmp_path / 'mine.yaml'
    scn_file.write_text('name: mine\nparameters: {n_vertices: 4, controller: laws.py:odd}\n')
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load(str(scn_file)).run['controller'] == f'{laws.resolve()}:odd'
    assert load('truss', {'controller': '../laws.py:odd'}).run['controller'] == f'{laws.resolve()}:odd'
    assert load('truss', {'controller': DELAYED}).run['controller'] == DELAYED


GLOBAL_STATE = textwrap.dedent('''
    from . import helper          # a relative import: the copy keeps its package

    built = []                    # module globals: each vertex's copy has its own

    def make(vertex):
        built.append(vertex.index)
        seen = list(built)
        return lambda inp: helper.SCALE * len(seen)
''')


def test_a_package_modules_globals_are_each_vertexs_own_in_a_local_run(tmp_path, monkeypatch):
    """One process builds every vertex's law in a local run; a package.module controller's globals are
    still per vertex there, as in a DDS run's one process per vertex (they were shared: the third
    vertex's law saw three entries). A package's __init__ is imported once and shared."""
    pkg = tmp_path / 'ctl_pkg_globals'
    pkg.mkdir()
    (pkg / '__init__.py').write_text('built = []\n\ndef make(vertex):\n    built.append(vertex.index)\n'
                                     '    seen = list(built)\n    return lambda inp: 1e-3 * len(seen)\n')
    (pkg / 'helper.py').write_text('SCALE = 1e-3\n')
    (pkg / 'stateful.py').write_text(GLOBAL_STATE)
    monkeypatch.syspath_prepend(str(tmp_path))
    laws = [vertex_law('ctl_pkg_globals.stateful:make', {}, VertexInfo(i, 3, 0.01)) for i in range(3)]
    assert [law(0, 0.0, 0.0, 0.0, 0.0, 0.012, 0.0)[0] for law in laws] == [1e-3] * 3
    shared = [vertex_law('ctl_pkg_globals:make', {}, VertexInfo(i, 3, 0.01)) for i in range(3)]
    assert [law(0, 0.0, 0.0, 0.0, 0.0, 0.012, 0.0)[0] for law in shared] == pytest.approx([1e-3, 2e-3, 3e-3])

def test_the_default_law_is_the_papers_odd_torque():
    from sim_bridge.torque_law import odd_torque
    law = vertex_law('', {}, VertexInfo(1, 4, 0.01))
    assert law(3, 0.1, -0.2, 0.3, 0.006, 0.012, 0.001) == odd_torque(0.1, -0.2, 0.3, 0.006, 0.012, 0.001, True)


def test_cli_refuses_a_missing_controller_in_one_line():
    r = oddchain('run', 'truss', '--set', 'controller=missing.py:law', '--transport', 'local')
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'controller' in lines[0] and 'no such file' in lines[0], r.stderr


@pytest.mark.integration
def test_lockstep_dds_with_a_stateful_controller_equals_the_local_run_and_calls_it_once_per_tick(laws, tmp_path):
    """Every vertex process builds the controller; a tick_resend every millisecond (readings sent again,
    the same torque answered again) must not call a law twice for one tick."""
    from oddchain_nodes.dds_run import run_dds
    log_dir = tmp_path / 'calls'
    log_dir.mkdir()
    over = {'duration': '3', 'controller': DELAYED, 'controller_args': '{delay_ticks: 3}'}
    local = run_local(load('truss', over))
    out = run_dds(load('truss', over), over, say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['ticks'] == 300, out.get('error')
    diff = np.max(np.abs(np.load(out['trajectory_npz'])['dtheta'] - np.array(local.recording.dtheta)))
    assert diff < LOCKSTEP_ANGLE_TOL, diff
    assert_no_leftovers(out['pids'].values())

    over = {'duration': '1', 'tick_resend': '0.001', 'controller': f'{laws}:odd',
            'controller_args': json.dumps({'log_dir': str(log_dir)})}
    out = run_dds(load('truss', over), over, say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['ticks'] == 100, out.get('error')
    assert out['tick_resends'] > 0, 'no resend happened: the test would not test the once-per-tick rule'
    calls = _ticks(log_dir)
    assert sorted(calls) == [0, 1, 2, 3]
    assert all(c == list(range(100)) for c in calls.values()), {i: len(c) for i, c in calls.items()}
    assert_no_leftovers(out['pids'].values())

    # Realtime: once per reading received (best effort: a reading may be lost, none handled twice).
    rt_dir = tmp_path / 'realtime'
    rt_dir.mkdir()
    over = {'duration': '1', 'controller': f'{laws}:odd', 'controller_args': json.dumps({'log_dir': str(rt_dir)})}
    out = run_dds(load('truss', over), over, clock='realtime', say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['ticks'] == 100, out.get('error')
    calls = _ticks(rt_dir)
    assert sorted(calls) == [0, 1, 2, 3]
    for c in calls.values():
        assert c == sorted(set(c)) and len(c) >= 50 and c[-1] <= 99, c     # none twice; most of them
    assert_no_leftovers(out['pids'].values())


@pytest.mark.integration
def test_a_law_failing_in_a_vertex_process_stops_the_dds_run_and_says_why(laws):
    from oddchain_nodes.dds_run import run_dds
    over = {'duration': '5', 'controller': f'{laws}:odd', 'controller_args': '{fail_vertex: 2, fail_tick: 40}'}
    out = run_dds(load('truss', over), over, say=lambda s: None)
    assert out['launcher_exit_code'] == 3 and out['failed_node'] == '/chain/v02', out
    assert 'raised at vertex 2, tick 40: ZeroDivisionError: the test asked for it' in out['error'], out['error']
    assert out['ticks'] <= 41
    assert_no_leftovers(out['pids'].values())


def test_a_recording_keeps_the_controller_and_its_source(laws, tmp_path):
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.dds_run import run_metadata
    from oddchain_nodes.local_record import record_local
    over = {'duration': '0.5', 'controller': f'{laws}:odd', 'controller_args': '{scale: 0.5}'}
    scn = load('truss', over)
    path = tmp_path / 'run.mcap'
    record_local(path, scn, run_local(scn), run_metadata(scn, over, 'lockstep'))
    meta = read_recording(path).run_metadata()
    assert meta['parameters']['controller'] == f'{laws.resolve()}:odd'
    assert meta['parameters']['controller_args'] == {'scale': 0.5}
    assert meta['controller_source'] == LAWS


def test_one_controller_argument_can_be_set_and_swept(tmp_path):
    from oddchain_nodes.sweep import sweep
    scn = load('truss', {'controller': DELAYED, 'controller_args': '{delay_ticks: 5, other: 1}',
                         'controller_args.delay_ticks': '2'})
    assert scn.run['controller_args'] == {'delay_ticks': 2, 'other': 1}
    rows = sweep('truss', 'controller_args.delay_ticks', [0.0, 10.0], tmp_path / 'sweep',
                 {'controller': DELAYED, 'duration': '4'})
    freq = [r['summary']['snap_frequency_hz'] for r in rows]
    default = run_local(load('truss', {'duration': '4'})).summary['snap_frequency_hz']
    assert freq[0] == default and 0 < freq[1] < freq[0], freq      # a 100 ms delay slows the snapping
    assert 'controller_args.delay_ticks' in (tmp_path / 'sweep' / 'table.csv').read_text().splitlines()[0]


def test_controller_arguments_read_numbers_as_yaml_1_2_does(tmp_path):
    """PyYAML reads 3e-4 as the string '3e-4' (YAML 1.1 wants 3.0e-4): a controller got a string and
    failed at tick 0 ("can't multiply sequence by non-int of type 'float'")."""
    assert load('truss', {'controller': DELAYED, 'controller_args.gain': '3e-4'}).run['controller_args'] == {'gain': 3e-4}
    assert load('truss', {'controller': DELAYED, 'controller_args': '{gain: 3e-4, xs: [1e-3, 2]}'}).run[
        'controller_args'] == {'gain': 3e-4, 'xs': [1e-3, 2]}
    scn_file = tmp_path / 'mine.yaml'
    scn_file.write_text(f'parameters: {{n_vertices: 4, ko: 6e-3, controller: "{DELAYED}", '
                        'controller_args: {gain: 3e-4}}\n')
    scn = load(str(scn_file))
    assert scn.run['controller_args'] == {'gain': 3e-4} and scn.chain.ko == 6e-3


def test_stability_refuses_a_controller_before_it_settles_anything():
    r = oddchain('stability', 'walker', '--set', f'controller={DELAYED}')
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        f"oddchain stability: controller = '{DELAYED}' is not allowed here: the rigid-arm model linearises the "
        "paper's odd torque law, not a user's controller"], r.stderr


@pytest.mark.parametrize('delay', [0, 3, 5])
def test_the_papers_response_time_test_measures_a_controllers_delay(delay):
    """The 2-unit impulse test (scenario response-time) sees a sense-to-actuate delay of ``delay`` ticks
    as exactly that much more response time (lockstep: the paper's law answers within its tick)."""
    s = run_local(load('response-time', {'controller': DELAYED, 'controller_args.delay_ticks': str(delay)})).summary
    assert s['response_time_s'] == pytest.approx(delay * 0.01, abs=1e-9), s
