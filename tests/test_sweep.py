"""``oddchain sweep``: points, table, resume after an interruption, bad input."""
from __future__ import annotations

import csv
import json

from conftest import oddchain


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


def test_sweep_bad_input_is_one_line(tmp_path):
    for args, expect in ((['--param', 'nope', '--values', '1'], 'nope'),
                         (['--param', 'ko', '--range', '1', '0', '0.1'], '--range'),
                         (['--param', 'ko'], '--values LIST or --range'),
                         (['--param', 'ko', '--values', '1,x'], '--values'),
                         (['--param', 'ko', '--values', '1', '--jobs', '2', '--transport', 'dds'], '--jobs')):
        r = oddchain('sweep', 'truss', *args, '--out', str(tmp_path / 'x'))
        assert r.returncode == 1, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0], (args, r.stderr)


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
    again = oddchain(*args)                           # both branches done: nothing reruns
    assert again.returncode == 0 and json.loads(again.stdout) == rows
    assert len((out / 'protocol.jsonl').read_text().splitlines()) == 2
    bad = oddchain('sweep', 'truss', '--param', 'mass', '--values', '0.1', '--protocol', '--out', str(out))
    assert bad.returncode == 1 and 'not allowed with --protocol' in bad.stderr
