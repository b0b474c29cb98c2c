"""``oddchain sweep``: points, table, resume after an interruption, bad input."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import ROOT, children, cpu_ticks, oddchain, wait_for


def test_sweep_table_and_resume(tmp_path):
    out = tmp_path / 'sw'
    r = oddchain('sweep', 'truss', '--param', 'ko', '--values', '0.003,0.006', '--duration', '6',
                 '--out', str(out))
    assert r.returncode == 0, r.stderr
    first = [json.loads(line) for line in (out / 'points.jsonl').read_text().splitlines()]
    assert [p['value'] for p in first] == [0.003, 0.006]
    # "Interrupted" and started again with one more value: only the new point runs.
    r = oddchain('sweep', 'truss', '--param', 'ko', '--range', '0.003', '0.0075', '0.0015', '--duration', '6',
                 '--jobs', '2', '--out', str(out), '--json')
    assert r.returncode == 0, r.stderr
    points = [json.loads(line) for line in (out / 'points.jsonl').read_text().splitlines()]
    assert len(points) == 4 and points[:2] == first
    table = json.loads(r.stdout)
    assert [row['ko'] for row in table] == [0.003, 0.0045, 0.006, 0.0075]
    assert [row['snapping'] for row in table] == [False, False, True, True]    # ko_c/B ~ 0.23, B = 20 mN m/rad
    with open(out / 'table.csv') as fh:
        assert len(list(csv.DictReader(fh))) == 4
    assert _is_png(out / 'sweep.png')
    again = oddchain('sweep', 'truss', '--param', 'ko', '--range', '0.003', '0.0075', '0.0015', '--duration', '6',
                     '--out', str(out))                # every point done: the table and figure again
    assert again.returncode == 0 and f'figure {out / "sweep.png"}' in again.stdout, again.stdout


def _is_png(path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_the_figure_draws_the_observables_that_change(tmp_path):
    from oddchain_nodes.sweep import MAX_PANELS, figure_columns, write_rows
    rows = [{'ko': k, 'snapping': k > 1, 'snap_frequency_hz': 0.5 * k, 'ko_over_b': 0.3, 'wall_time_s': 0.1 * k,
             'snap_frequency_source': 'FFT', 'error': None if k else 'x'} for k in (0, 1, 2)]
    # snapping (a bool that changes) and the frequency; not the constant, the bookkeeping, the string.
    assert figure_columns(rows, 'ko') == ['snapping', 'snap_frequency_hz']
    write_rows(rows, tmp_path, 'ko')
    assert _is_png(tmp_path / 'sweep.png')
    write_rows([{**r, 'snapping': False, 'snap_frequency_hz': 0.0} for r in rows], tmp_path, 'ko')
    assert not (tmp_path / 'sweep.png').exists()          # nothing changes: no figure, and no stale one
    many = [{'ko': k, **{f'c{i}': k * i for i in range(1, 20)}} for k in (0, 1)]
    assert figure_columns(many, 'ko') == [f'c{i}' for i in range(1, MAX_PANELS + 1)]


def test_the_figure_gives_the_swept_parameter_its_si_unit():
    """The x axis says the table's unit, from the parameter's own doc (a sweep given in degrees is
    tabled in rad); none where the doc gives none."""
    from oddchain_nodes.core.scenario import field_unit
    assert [field_unit(k) for k in ('tilt', 'ko', 'duration', 'n_vertices', 'friction_coefficient', 'nope')] == \
        ['rad', 'N m/rad', 's', None, None, None]


def test_sweep_bad_input_is_one_line(tmp_path):
    for args, expect in ((['--param', 'nope', '--values', '1'], 'nope'),
                         (['--param', 'ko', '--range', '1', '0', '0.1'], '--range'),
                         (['--param', 'ko'], '--values LIST or --range'),
                         (['--param', 'ko', '--values', '1,x'], '--values'),
                         (['--param', 'strain', '--values', '0.1bit'], "strain = '0.1bit': bit (a motor gain"),
                         (['--param', 'ko', '--values', '0.01bit', '--unit', 'bit'], 'plain numbers (in bit)'),
                         (['--param', 'ko', '--values', '1', '--jobs', '2', '--transport', 'dds'], '--jobs')):
        r = oddchain('sweep', 'truss', *args, '--out', str(tmp_path / 'x'))
        assert r.returncode == 1, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0], (args, r.stderr)


def test_sweep_values_in_bits_or_degrees_are_swept_in_si():
    """The paper gives its truss sweep in the motors' digital units: -0.0035 to 0.0035 bit by 0.0002 bit."""
    from oddchain_nodes.sweep import parse_values
    si = parse_values(None, [-0.0035, 0.0035, 0.0002], 'ko', 'bit')
    assert len(si) == 36 and si[0] == pytest.approx(-2.961e-3) and si[-1] == pytest.approx(2.961e-3)
    assert np.diff(si) == pytest.approx(np.full(35, 1.692e-4))
    assert parse_values('0.01bit, 0.0084', None, 'ko') == pytest.approx([8.46e-3, 8.4e-3])
    assert parse_values('0,5.73', None, 'tilt', 'deg') == pytest.approx([0.0, math.radians(5.73)])
    assert parse_values('0.1,0.2', None, 'strain') == [0.1, 0.2]


def test_protocol_steps_ko_within_one_run_per_branch_and_resumes(tmp_path):
    """The paper's truss protocol: up from 0 and down from 0, each ko held 10 s in one continuous run."""
    out = tmp_path / 'proto'
    args = ('sweep', 'truss', '--param', 'ko', '--range', '-0.006', '0.006', '0.003', '--duration', '10',
            '--protocol', '--out', str(out), '--json')
    r = oddchain(*args)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    got = [(x['branch'], x['ko'], x['snapping']) for x in rows]
    assert got == [('up', 0.0, False), ('up', 0.003, False), ('up', 0.006, True),
                   ('down', 0.0, False), ('down', -0.003, False), ('down', -0.006, True)]
    assert [x['t_start_s'] for x in rows] == [0.0, 10.0, 20.0] * 2
    assert len((out / 'protocol.jsonl').read_text().splitlines()) == 2
    assert _is_png(out / 'sweep.png')                 # one line per branch
    again = oddchain(*args)                           # both branches done: nothing reruns
    assert again.returncode == 0 and json.loads(again.stdout) == rows
    assert len((out / 'protocol.jsonl').read_text().splitlines()) == 2
    bad = oddchain('sweep', 'truss', '--param', 'mass', '--values', '0.1', '--protocol', '--out', str(out))
    assert bad.returncode == 1 and 'not allowed with --protocol' in bad.stderr
    bad = oddchain('sweep', 'truss', '--param', 'tau_max', '--values', '0.01', '--protocol', '--out', str(out))
    assert bad.returncode == 1 and bad.stderr.strip() == ('oddchain sweep: tau_max = 0.0 is not allowed: must be > 0 '
                                                          '(each --protocol branch starts from tau_max = 0)'), bad.stderr


def test_a_failed_point_runs_again_on_resume(tmp_path):
    """A point whose run failed stays in points.jsonl (its error is the record) but is not done."""
    out = tmp_path / 'sw'
    out.mkdir()
    failed = {'scenario': 'truss', 'param': 'ko', 'value': 0.006,
              'summary': {'error': 'launch failed (exit 3); node: /chain/v01'}}
    (out / 'points.jsonl').write_text(json.dumps(failed) + '\n')
    r = oddchain('sweep', 'truss', '--param', 'ko', '--values', '0.006', '--duration', '6', '--out', str(out), '--json')
    assert r.returncode == 0, r.stderr
    lines = [json.loads(line) for line in (out / 'points.jsonl').read_text().splitlines()]
    assert len(lines) == 2 and lines[0] == failed and 'error' not in lines[1]['summary']
    assert [row['snapping'] for row in json.loads(r.stdout)] == [True]


def _sigint_when(cmd: list[str], ready, timeout: float = 180, started: list | None = None):
    """Start ``cmd`` in its own process group, SIGINT the group (a terminal's Ctrl-C) once ``ready()``;
    returns (process, stderr, seconds from the signal to the exit). ``started`` gets the process."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    if started is not None:
        started.append(p)
    try:
        wait_for(ready, timeout, what='the sweep to get going')
        os.killpg(p.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, err = p.communicate(timeout=60)
        return p, err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_ctrl_c_stops_a_parallel_sweep_at_once(tmp_path):
    """--jobs 2, Ctrl-C while both workers run a long point: the workers are terminated, not waited
    for (they used to finish their points, which were then thrown away), and none prints a
    traceback."""
    out = tmp_path / 'sw'
    values = ','.join(f'{0.006 + k * 1e-4:.4f}' for k in range(4))
    cmd = [str(ROOT / 'oddchain'), 'sweep', 'truss', '--param', 'ko', '--values', values, '--duration', '20000',
           '--jobs', '2', '--out', str(out)]
    procs = []

    def workers_busy():
        if not procs:
            return False
        kids = children(procs[0].pid)
        return len(kids) >= 2 and all(cpu_ticks(k) > 50 for k in kids[:2])    # 0.5 s of CPU each
    p, err, took = _sigint_when(cmd, workers_busy, started=procs)
    assert p.returncode == 130, err
    assert 'interrupted (SIGINT): 0 completed points are kept' in err and 'Traceback' not in err, err
    assert took < 20, f'{took:.1f} s from Ctrl-C to the exit'
    assert not (out / 'points.jsonl').is_file()


@pytest.mark.integration
def test_ctrl_c_stops_a_dds_sweep_and_does_not_keep_the_point_cut_short(tmp_path):
    """Over DDS the launcher takes the signal. The sweep used to record the point cut short as done
    and go on with the next value; now it stops, keeps the completed point only, exits 130."""
    out = tmp_path / 'sw'
    cmd = [str(ROOT / 'oddchain'), 'sweep', 'truss', '--param', 'ko', '--values', '0.003,0.006,0.009',
           '--duration', '20', '--transport', 'dds', '--out', str(out)]
    pts = out / 'points.jsonl'
    p, err, _ = _sigint_when(cmd, lambda: pts.is_file() and pts.read_text().count('\n') >= 1)
    assert p.returncode == 130, err
    assert 'interrupted (SIGINT): 1 completed point is kept' in err, err
    lines = [json.loads(line) for line in pts.read_text().splitlines()]
    assert [x['value'] for x in lines] == [0.003] and not lines[0]['summary'].get('error')


def test_protocol_holds_report_how_often_the_motors_saturate(tmp_path):
    """A non-truss protocol's holds carry saturated_fraction: none at ko = 0, all at a tau_max the odd
    torque exceeds throughout."""
    r = oddchain('sweep', 'crawler', '--param', 'ko', '--values', '0.02', '--protocol', '--duration', '4',
                 '--set', 'tau_max=0.002', '--out', str(tmp_path / 'p'), '--json')
    assert r.returncode == 0, r.stderr
    got = [(x['branch'], x['ko'], x['saturated_fraction']) for x in json.loads(r.stdout)]
    assert got == [('up', 0.0, 0.0), ('up', 0.02, 1.0)], got
