"""``oddchain report``: every figure it promises, the truss figures within the issue's bounds."""
from __future__ import annotations

import json
import math

import pytest

from conftest import assert_no_leftovers, oddchain, on_both_cores

KO_C_TOL = 0.05                    # issue 6: onset ko_c/B within 5 % of 1/(2 sqrt 5)
EXPONENT, EXPONENT_TOL = 0.5, 0.1  # issue 6: fitted frequency exponent 0.5 +- 0.1


FIGURES = ('truss_frequency_vs_ko.png', 'truss_collapse.png', 'truss_phase_diagram.png', 'waves_kymograph.png',
           'buckled-chain/kymograph_torques.png', 'buckled-chain/modes.png', 'crawler_speed_vs_ko.png',
           'walker_velocity_vs_tilt.png', 'walker_regimes.png', 'walker_window.png', 'walker_lean_stability.png',
           'kick_recovery.png', 'follower.png', 'digger_holes.png', 'digger_depth.png')
SECTIONS = ('## Crawler', '## Walker', '### Which sign of ko walks', '## Recovery after kicks', '## Follower forces', '## Digger',
            '### Hole width vs bed depth')

#: A report of every experiment on small grids and short runs (the figures are drawn from real runs,
#: each section's code is the report's own): the suite's check that every figure and table is written.
#: The full report (~6 min on the 2-core machine on a slow day) is the ``long`` test below.
SMALL = {'ONSET_RESOLUTION': 0.05, 'KO_GRID': [0.1, 0.2, 0.3, 0.4, 0.5], 'EXPONENT_DELTAS': (0.02, 0.08),
         'STRAINS': (0.02, 0.06), 'CRAWLER_KO': (0.006, 0.060), 'WALKER_TILT': (0.0, 0.2),
         'WALKER_REGIME_KO': (0.00846, 0.030), 'WALKER_HELD_TILT': (0.0, 0.2), 'WALKER_REGIME_RUN': {'duration': '10'},
         'WALKER_WINDOW': ((0.019, 0.15), (0.019, 0.15)),        # the stability takes its mu from row 1
         'WALKER_WINDOW_TILT': (0.0, 0.2),
         'WALKER_WINDOW_RUN': {'duration': '10'}, 'WALKER_SIGNS': ((0.019, 0.15, {'duration': '10'}),),
         'WALKER_SIGNS_TILT': (0.0, 0.2), 'WALKER_STABILITY_KO': (0.004, 0.00846, 0.03),
         'WALKER_STABILITY_GAMMA': (2e-3, 7.38e-3), 'WALKER_STABILITY_VARIANTS': (('gravity', 0.25),),
         'WALKER_STABILITY_TILTS': (0.0, 0.2), 'WALKER_STABILITY_SETTLE_S': 10.0, 'FOLLOWER_FORCES': (0.0, 1.0, -1.0),
         'DIGGER_SEEDS': (0,), 'DIGGER_DEPTH_BEADS': (100,)}


def _figures_and_sections(out, md: str):
    assert not (out / 'partial.json').exists()             # results.json replaces it at the end
    for fig in FIGURES:
        assert (out / fig).stat().st_size > 10_000, fig
        assert fig in md or fig.split('/')[-1] in md, fig
    for section in SECTIONS:
        assert section in md, section


def test_a_small_report_writes_every_figure_and_table_and_redraws_them_from_its_results(tmp_path, monkeypatch,
                                                                                          capsys):
    import argparse
    import multiprocessing
    from oddchain_nodes import report
    # The workers see the small grids only if they are forked from this process (CPython 3.11-3.13 on
    # Linux); with another start method they would import the report afresh, so run in this process.
    jobs = 2 if multiprocessing.get_start_method() == 'fork' else 1
    for name, value in SMALL.items():
        assert hasattr(report, name), name
        monkeypatch.setattr(report, name, value)
    out = tmp_path / 'report'
    assert report.main_args(argparse.Namespace(out_dir=str(out), reuse=False, jobs=jobs)) == 0
    md = (out / 'report.md').read_text()
    _figures_and_sections(out, md)
    res = json.loads((out / 'results.json').read_text())
    assert [s['hinge_stiffness'] for s in res['truss']] == [20e-3, 8.5e-3, 6.8e-3]
    assert len(res['phase_diagram']) == 2 * 5 and len(res['crawler']['grid']) == 3
    rg = res['walker']['regimes']
    assert len(res['walker']['grid']) == 2 and len(rg['free_rail']) == 4 and len(rg['held_rail']) == 2
    st = res['walker']['stability']
    assert len(st['gamma']) == 2 and len(st['variants']) == 1 and len(st['tilts']) == 2
    assert [r['ko_nm_per_rad'] for r in res['walker']['signs']['rows']] == [0.019, -0.019]
    assert [len(d['runs']) for d in res['digger'].values()] == [1, 1, 1] and list(res['digger_depths']) == ['100']
    assert 'walker (ko = 30 mN m/rad): velocity toward the lean increasing with phi' in capsys.readouterr().out
    # --reuse redraws the figures and rewrites the Markdown from results.json, running nothing
    (out / 'truss_collapse.png').unlink()
    (out / 'report.md').unlink()
    monkeypatch.setattr(report, 'SECTIONS', ())
    assert report.main_args(argparse.Namespace(out_dir=str(out), reuse=True, jobs=1)) == 0
    assert 'reusing' in capsys.readouterr().err
    assert (out / 'report.md').read_text() == md and (out / 'truss_collapse.png').is_file()


@pytest.mark.long
def test_report_writes_markdown_figures_and_paper_numbers(tmp_path):
    out = tmp_path / 'report'
    r = oddchain('report', str(out), timeout=900)
    assert r.returncode == 0, r.stderr
    md = (out / 'report.md').read_text()
    _figures_and_sections(out, md)
    res = json.loads((out / 'results.json').read_text())
    theory = 1 / (2 * math.sqrt(5))
    assert [s['hinge_stiffness'] for s in res['truss']] == [20e-3, 8.5e-3, 6.8e-3]
    for s in res['truss']:
        assert abs(s['ko_c_over_b'] - theory) / theory < KO_C_TOL, s['ko_c_over_b']
        assert abs(s['exponent'] - EXPONENT) < EXPONENT_TOL, s['exponent']
    waves = res['waves']
    assert waves['+0.034']['summary']['wave_direction'] == -waves['-0.034']['summary']['wave_direction'] != 0
    assert res['buckled_chain']['analysis']['snapping']
    crawl = {g['ko_nm_per_rad']: g for g in res['crawler']['grid']}
    assert crawl[0.012]['velocity_m_s'] == pytest.approx(-crawl[-0.012]['velocity_m_s'], rel=0.05)
    assert crawl[0.006]['gait'] == 'crawling' and crawl[0.060]['gait'] == 'bouncing'
    assert isinstance(res['walker']['increasing_with_phi'], bool)
    rg = res['walker']['regimes']
    assert len(rg['free_rail']) == 18 and len(rg['held_rail']) == 4
    assert all(not r.get('error') and r['com_stroke_m'] >= 0 and r['ground_slip_m'] >= 0
               for r in rg['free_rail'] + rg['held_rail'])
    assert [r['ko_nm_per_rad'] for r in res['walker']['signs']['rows']] == [0.019, -0.019, 0.030, -0.030]
    wn = res['walker']['window']['rows']
    assert len(wn) == 4 and all(len(r['grid']) == 7 and math.isfinite(r['at_zero_tilt_m_s']) for r in wn)
    st = res['walker']['stability']
    assert st['base']['converged'] and len(st['gamma']) == 10 and len(st['variants']) == 11 and len(st['tilts']) == 7
    assert st['base']['leading_at_paper_ko_per_s'] < 0               # the lean is stable at the paper's ko
    assert res['kicks']['summary']['all_recovered']
    fo = res['follower']
    assert len(fo['grid']) == 11 and all(r['rigid_stable'] == 2 and r['rest_gap_l0'] >= 0 for r in fo['grid'])
    assert 'four-bar linkage' in md and abs(fo['rigid_work_per_turn_l0']) > 0
    dig = res['digger']
    assert set(dig) == {'+0.0423', '-0.0423', '+0.0000'}
    for d in dig.values():
        assert len(d['runs']) == 4 and all(r['hole_width_m'] > 0 for r in d['runs'])
    depths = res['digger_depths']
    assert sorted(int(k) for k in depths) == [100, 200, 300]
    surfaces = [depths[k]['bed_surface_m'] for k in ('100', '200', '300')]
    assert surfaces == sorted(surfaces) and surfaces[-1] < dig['+0.0423']['runs'][0]['bed_surface_m']
    for d in depths.values():
        assert set(d['by_ko']) == {'+0.0423', '-0.0423'}
        assert all(len(b['hole_widths_m']) == 4 and min(b['hole_widths_m']) > 0 for b in d['by_ko'].values())
    # --reuse rewrites the figures and the Markdown from results.json without rerunning
    (out / 'truss_collapse.png').unlink()
    r2 = oddchain('report', str(out), '--reuse', timeout=120)
    assert r2.returncode == 0 and 'reusing' in r2.stderr, r2.stderr
    assert (out / 'truss_collapse.png').is_file()


def test_the_report_runs_the_same_over_worker_processes():
    """The report spreads each experiment's runs over --jobs workers; the numbers must not change."""
    from oddchain_nodes import report
    alone = report.crawler(lambda: None)
    with report.worker_pool(2):
        ticks = []
        pooled = report.crawler(lambda: ticks.append(1))
    assert pooled == alone and len(ticks) == len(alone['grid']) == 10


def test_ctrl_c_stops_the_report_and_its_workers(tmp_path):
    import os
    import signal
    import subprocess
    import time
    from conftest import ROOT, children, cpu_ticks, wait_for
    p = subprocess.Popen([str(ROOT / 'oddchain'), 'report', str(tmp_path / 'r'), '--jobs', '2'],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for(lambda: len(children(p.pid)) >= 2 and all(cpu_ticks(k) > 50 for k in children(p.pid)[:2]),
                 120, what='two busy workers')
        workers = children(p.pid)
        os.killpg(p.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, err = p.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130 and 'oddchain report: interrupted (SIGINT)' in err, err
    assert 'Traceback' not in err, err
    assert took < 20, f'{took:.1f} s from Ctrl-C to the exit'
    assert_no_leftovers(workers)


def test_an_interrupted_report_goes_on_with_the_next_experiment(tmp_path, monkeypatch):
    """Each experiment is kept in partial.json as it ends; started again at the same clean revision the
    report runs only the ones left (not with local changes or another revision: the code may differ)."""
    from oddchain_nodes import report
    calls = []

    def section(name, fail=None):
        def run(tick, out):
            calls.append(name)
            tick()
            if fail and fail[0]:
                raise KeyboardInterrupt
            return {'name': name}
        return run
    stop = [True]
    monkeypatch.setattr(report, 'SECTIONS', (('a', 'first', section('a')), ('b', 'second', section('b', stop)),
                                             ('c', 'third', section('c'))))
    with pytest.raises(KeyboardInterrupt):
        report._run_sections(tmp_path, 'abc123', jobs=1)
    assert calls == ['a', 'b']
    assert json.loads((tmp_path / report.PARTIAL_FILE).read_text())['sections'] == {'a': {'name': 'a'}}
    stop[0] = False
    calls.clear()
    res = report._run_sections(tmp_path, 'abc123', jobs=1)
    assert calls == ['b', 'c'] and [res[k]['name'] for k in 'abc'] == ['a', 'b', 'c'] and res['runs'] == 3
    calls.clear()
    report._run_sections(tmp_path, 'def456', jobs=1)              # another revision: everything again
    assert calls == ['a', 'b', 'c']
    calls.clear()
    report._run_sections(tmp_path, 'def456+dirty', jobs=1)        # local changes: everything again
    assert calls == ['a', 'b', 'c']


def _onset_alone(material) -> float:
    from oddchain_nodes import report
    return report.truss_onsets([material], lambda: None)[0]


def test_the_truss_onsets_step_together_and_equal_one_bisection_per_material():
    """The three materials' bisections run side by side (one run each per step, over the workers):
    the same onsets as a bisection of each material alone, with the same number of runs."""
    from oddchain_nodes import report
    alone = on_both_cores(_onset_alone, report.TRUSS_MATERIALS)     # each material alone, two at a time
    ticks = []
    with report.worker_pool(2):
        together = report.truss_onsets(report.TRUSS_MATERIALS, lambda: ticks.append(1))
    steps = math.ceil(math.log2(0.4 / report.ONSET_RESOLUTION))
    assert together == alone and len(ticks) == len(alone) * (2 + steps)
    assert all(abs(r / (1 / (2 * math.sqrt(5))) - 1) < KO_C_TOL for r in together), together


def test_a_walking_speed_grows_with_phi_only_by_what_the_report_can_show():
    """'Grows with phi up to' counts a step only where the speed toward the lean (-v) grows by the
    0.01 mm/s the report prints: the window's 18.5 mN m/rad row went 0.000 -> 0.0025 mm/s from
    phi = 0 to 0.05, which its summary called growth."""
    from oddchain_nodes.report import _increasing_up_to

    def grid(speeds_mm_s):
        return [{'tilt_rad': 0.05 * i, 'velocity_mean_m_s': -v * 1e-3} for i, v in enumerate(speeds_mm_s)]
    assert _increasing_up_to(grid([0.0, 0.0025, 0.0015, 0.0297, 0.19])) == 0.0
    assert _increasing_up_to(grid([0.0, 0.10, 0.20, 0.34, 0.30])) == pytest.approx(0.15)
    assert _increasing_up_to(grid([0.0, 0.10, 0.20, 0.34, 0.52])) == pytest.approx(0.2)
