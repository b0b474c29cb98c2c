"""Scenario validation: every bad input refused before the run, with field, value and range."""
import math
import re

import pytest

from oddchain_nodes.core.scenario import build, list_scenarios, load
from sim_bridge.physics import ParameterError


@pytest.mark.parametrize('key,value,expect', [
    ('n_vertices', 1, 'n_vertices = 1'),
    ('hinge_stiffness', -0.01, 'hinge_stiffness'),
    ('hinge_damping', -1.0, 'hinge_damping'),
    ('mass', -0.2, 'mass = -0.2'),
    ('ko', math.nan, 'ko'),
    ('tau_max', math.inf, 'tau_max'),
    ('strain', 1.2, 'strain = 1.2'),
    ('duration', -1.0, 'duration'),
    ('rt_priority', 100, 'rt_priority = 100'),
])
def test_bad_values_refused_with_field_and_range(key, value, expect):
    with pytest.raises(ParameterError) as err:
        load('truss', {key: value})
    msg = str(err.value)
    assert expect in msg and 'not allowed' in msg and '\n' not in msg


def test_compression_needs_fixed_ends():
    with pytest.raises(ParameterError, match='strain'):
        build('x', '', {'n_vertices': 5, 'strain': 0.1, 'left_end': 'free', 'right_end': 'clamped'})


@pytest.mark.parametrize('scenario, n, ok', [
    ('truss', 2, False), ('truss', 3, True),                 # clamp_anchor: each clamp fixes its end vertex
    ('buckled-chain', 4, False), ('buckled-chain', 5, True),  # each clamp fixes its two end vertices
])
def test_a_chain_its_ends_leave_no_vertex_free_is_refused(scenario, n, ok):
    """A chain of n vertices between two clamps: with no free vertex there is nothing to integrate
    (the engine would run zero equations and report a chain at rest), so it is refused by name."""
    overrides = {'n_vertices': n, 'strain': 0}
    if ok:
        assert load(scenario, overrides).chain.free_vertices() == 1
        return
    with pytest.raises(ParameterError) as err:
        load(scenario, overrides)
    msg = str(err.value)
    assert f'n_vertices = {n} is not allowed' in msg and 'no vertex free' in msg and 'clamped' in msg, msg


def test_free_vertices_count_what_the_ends_fix():
    from sim_bridge.physics import ChainParams
    assert ChainParams(n_vertices=6, left_end='clamped', right_end='free').free_vertices() == 4
    assert ChainParams(n_vertices=6, left_end='clamped', right_end='free', clamp_anchor=True).free_vertices() == 5
    assert ChainParams(n_vertices=3, left_end='pinned', right_end='pinned').free_vertices() == 1
    assert ChainParams(n_vertices=3, left_end='clamped', right_end='clamped').free_vertices() == 0   # share vertex 1
    assert ChainParams(n_vertices=2, left_end='free', right_end='free').free_vertices() == 2


def test_a_dds_run_that_would_not_fit_in_memory_is_refused_before_anything_starts(tmp_path, monkeypatch):
    """A process per vertex: a chain of hundreds over DDS would run the machine out of memory, so it
    is refused by name with the most vertices that fit (dds_run.check_memory); the ordinary runs fit."""
    from oddchain_nodes.dds_run import available_memory_mb, check_memory, memory_needed_mb, run_dds
    wave = load('wave', {'n_vertices': 200})
    check_memory(wave, 201, available_mb=memory_needed_mb(201))           # just fits
    with pytest.raises(ParameterError) as err:
        check_memory(wave, 201, available_mb=memory_needed_mb(201) - 1)
    msg = str(err.value)
    assert msg.startswith('n_vertices = 200 is not allowed over DDS on this machine: its 201 processes'), msg
    assert 'at most ~199 vertices here' in msg and '--transport local' in msg, msg
    assert memory_needed_mb(23) < 2048                    # the 22-vertex wave (bench dds): well under 2 GB
    avail = available_memory_mb()
    assert avail is not None and avail > 0
    n = 1000                                              # run_dds refuses it before it makes a process or a file
    if memory_needed_mb(n + 1) <= avail:
        pytest.skip(f'this machine could hold {n} vertex processes ({avail / 1024:.0f} GB available)')
    from oddchain_nodes import dds_run

    def no_launch(*args, **kwargs):                       # a run_dds without the check fails here, unlaunched
        raise AssertionError('run_dds went on to launch the run')
    monkeypatch.setattr(dds_run, 'Launcher', no_launch)
    before = set(tmp_path.iterdir())
    with pytest.raises(ParameterError, match=f'n_vertices = {n} is not allowed over DDS'):
        run_dds(load('wave', {'n_vertices': n}), {}, work_dir=tmp_path / 'run')
    assert set(tmp_path.iterdir()) == before


def test_set_strings_are_typed():
    s = load('truss', {'ko': '5e-3', 'n_vertices': '4', 'clamp_anchor': 'true'})
    assert s.chain.ko == 5e-3 and s.chain.n_vertices == 4 and s.chain.clamp_anchor is True
    with pytest.raises(ParameterError, match='expected int'):
        load('truss', {'n_vertices': '4.5'})


def test_named_units_are_read_as_si_for_the_fields_that_take_them():
    """core/units.py: the motors' gains in bits (paper Methods: 846 mN m/rad per bit), angles in degrees;
    a --set value, a scenario file's and a schedule's set alike. The run keeps SI values."""
    s = load('walker', {'ko': '0.01bit', 'digital_stiffness': '0.005 bit', 'tilt': '5.73deg'})
    assert s.chain.ko == pytest.approx(8.46e-3, rel=1e-12)           # the paper's walker: 0.01 bit
    assert s.chain.digital_stiffness == pytest.approx(4.23e-3, rel=1e-12)
    assert s.chain.tilt == pytest.approx(math.radians(5.73), rel=1e-12)
    assert s.all_parameters()['ko'] == pytest.approx(8.46e-3)
    s = build('x', '', {'n_vertices': 4, 'duration': 1.0, 'theta0': '180deg', 'ko': '-3.5e-3bit'},
              [{'t': 0.5, 'set': {'ko': '0.0002bit'}}])
    assert s.chain.theta0 == pytest.approx(math.pi) and s.chain.ko == pytest.approx(-2.961e-3)
    assert s.schedule[0].args['ko'] == pytest.approx(1.692e-4)       # the truss sweep's step
    for key, value, expect in (('ko', '5deg', "ko = '5deg' is not allowed: deg (an angle) is for tilt, theta0 only"),
                               ('strain', '0.1bit', "strain = '0.1bit' is not allowed: bit (a motor gain"),
                               ('ko', '1mNm', "ko = '1mNm' is not allowed: unknown unit 'mNm'"),
                               ('tilt', '100deg', 'tilt = 1.745')):            # converted, then range-checked
        with pytest.raises(ParameterError, match=re.escape(expect)):
            load('walker', {key: value})
    with pytest.raises(ParameterError, match=re.escape("schedule[0].set.ko = '1deg' is not allowed")):
        build('x', '', {'n_vertices': 4, 'duration': 1.0}, [{'t': 0.5, 'set': {'ko': '1deg'}}])


def test_schedule_validated():
    with pytest.raises(ParameterError, match=r'schedule\[0\].kick.vertex'):
        build('x', '', {'n_vertices': 4, 'duration': 1.0}, [{'t': 0.5, 'kick': {'vertex': 9}}])
    with pytest.raises(ParameterError, match=r'schedule\[0\].t'):
        build('x', '', {'n_vertices': 4, 'duration': 1.0}, [{'t': 5.0, 'set': {'ko': 1e-3}}])


@pytest.mark.parametrize('name', list_scenarios())
def test_a_scenario_written_out_by_scenario_yaml_loads_back_to_the_same_run(name, tmp_path, capsys):
    """`oddchain scenario NAME --yaml`: every parameter (defaults too) with its meaning as a comment; the
    file it prints, run as a user's own scenario, is the same run: parameters, schedule, name, paper."""
    from oddchain_nodes.cli import main
    assert main(['scenario', name, '--yaml', '--set', 'ko=0.01bit']) == 0
    text = capsys.readouterr().out
    assert '  ko: 0.00846  # k^o [N m/rad], non-reciprocity of every motor' in text
    path = tmp_path / 'mine.yaml'
    path.write_text(text)
    mine, shipped = load(str(path)), load(name, {'ko': '0.01bit'})
    assert mine.all_parameters() == shipped.all_parameters()
    assert [(e.t, e.kind, e.args) for e in mine.schedule] == [(e.t, e.kind, e.args) for e in shipped.schedule]
    assert (mine.name, mine.paper, mine.description) == (shipped.name, shipped.paper, shipped.description)


def test_scenario_lists_the_shipped_ones_and_shows_one_with_what_is_not_default(capsys):
    from oddchain_nodes.cli import main
    assert main(['scenario']) == 0
    listing = capsys.readouterr().out
    assert all(f'  {n} ' in listing for n in list_scenarios()) and 'Fig. 4g-h' in listing
    assert main(['scenario', 'truss', '--set', 'strain=0.05']) == 0
    shown = capsys.readouterr().out.splitlines()
    assert shown[0] == 'truss: Fig. 3 (odd von Mises truss)' and shown[2].startswith('  Four motorised vertices')
    start = shown.index('  parameters (SI units; * not the default):') + 1
    row = {line[5:].split()[0]: line for line in shown[start:] if not line.startswith('  schedule')}
    assert row['strain'].startswith('   * strain ') and '0.05' in row['strain'] and 'compression dl / span' in row['strain']
    assert row['tau_max'].startswith('     tau_max ') and 'motor saturation [N m]' in row['tau_max']
    assert main(['scenario', 'truss', '--set', 'nope=1']) == 1
    assert 'nope = ' in capsys.readouterr().err


def test_stability_takes_its_ko_in_bits_and_refuses_another_unit_as_a_usage_error(capsys):
    import argparse

    from oddchain_nodes.cli import build_parser
    from oddchain_nodes.core.units import arg_type
    assert arg_type('ko')('0.01bit') == pytest.approx(8.46e-3) and arg_type('ko')('3e-3') == 3e-3
    with pytest.raises(argparse.ArgumentTypeError, match="ko = '5deg' is not allowed"):
        arg_type('ko')('5deg')
    args = build_parser().parse_args(['stability', 'walker', '--from-ko', '0.01bit', '--ko-range', '0.001', '0.03bit',
                                      '0.0005'])
    assert args.from_ko == pytest.approx(8.46e-3) and args.ko_range == pytest.approx([0.001, 0.02538, 0.0005])
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(['stability', 'walker', '--from-ko', '5deg'])
    assert stop.value.code == 2 and "argument --from-ko: ko = '5deg' is not allowed" in capsys.readouterr().err
