"""The line a run's (and a recording's) figures end with: what it found beside what the paper says
(core.verdicts), for each kind of experiment; and ``run`` and ``analyze`` print it."""
from __future__ import annotations

import pytest

from conftest import oddchain
from oddchain_nodes.core.scenario import load
from oddchain_nodes.core.verdicts import PAPER_KO_C_OVER_B, verdict


def test_each_experiment_says_what_it_found_beside_the_paper():
    assert PAPER_KO_C_OVER_B == pytest.approx(0.2236, abs=1e-4)
    line = verdict(load('truss', {}), {'snapping': True, 'ko_over_b': 0.3, 'ticks': 10})
    assert line.startswith('self-snapping at ko/B = 0.300') and 'ko_c/B = 1/(2 sqrt 5) = 0.224' in line
    assert 'no oscillation' in verdict(load('follower', {}), {'snapping': False, 'theta_s_peak_to_peak_rad': 0.0})
    assert 'does not have' not in verdict(load('follower', {}), {'snapping': True, 'snap_frequency_hz': 1.0})
    wave = verdict(load('wave', {}), {'wave_direction': 1, 'wave_travel_vertices': 2.4, 'wave_asymmetry': 0.8})
    assert wave.startswith('the bending travels toward vertex 21 (+2.40 vertices') and 'flips with the sign of ko' in wave
    assert verdict(load('wave', {}), {'wave_direction': 0}).startswith('the bump stays')
    crawl = {'gait': 'crawling', 'velocity_m_s': 2.4e-3, 'velocity_bl_s': 6e-3, 'shape_wave_direction': 1}
    assert 'the way its shape wave runs (+1): yes' in verdict(load('crawler', {}), crawl)
    assert 'the way its shape wave runs (-1): no' in verdict(load('crawler', {}), {**crawl, 'shape_wave_direction': -1})
    assert verdict(load('crawler', {}), {'gait': 'at rest'}).startswith('at rest; paper')
    # the walker: phi > 0 leans toward -x, so v < 0 is toward the lean
    step = {'gait': 'stepping', 'velocity_m_s': -1e-3, 'com_stroke_m': 0.02}
    assert 'toward the lean (phi = 0.1 rad' in verdict(load('walker', {}), step)
    assert 'away from the lean (phi = -0.1 rad' in verdict(load('walker', {'tilt': '-0.1'}), step)
    assert 'with no lean' in verdict(load('walker', {'tilt': '0'}), step)
    assert 'Known gaps, walker' in verdict(load('walker', {}), step)
    kicks = {'kick_recovery': [{'ratio': 1.007, 'recovered': True}, {'ratio': 1.2, 'recovered': False}]}
    assert verdict(load('crawler-kicks', {}), kicks).startswith('1 of 2 kicks recovered (amplitude after / before: 1.007, 1.200)')
    rt = verdict(load('response-time', {}), {'response_time_s': 0.06, 'response_resolution_s': 0.01, 'clock': 'realtime',
                                             'paper_response_bound_s': 0.05})
    assert rt.startswith('the neighbour reacted 60 ms after the kick') and 'beyond the paper\'s 50 ms bound' in rt
    assert verdict(load('digger', {}), {'hole_width_m': 0.0357, 'beads_displaced': 280, 'shape_wave_direction': -1}) \
        .startswith('a hole 35.7 mm wide, 280 beads displaced, shape wave -1 at ko = +42.3 mN m/rad')
    assert 'a_1 and a_2' in verdict(load('buckled-chain', {}), {'dominant_frequency_hz': 0.1, 'hinge_swing_rad': 1.4})
    # nothing to judge: a run stopped before its first tick, a kind without its figures
    assert verdict(load('truss', {}), {'ticks': 0, 'snapping': False}) is None
    assert verdict(load('wave', {}), {}) is None and verdict(load('crawler', {}), {}) is None


def test_run_and_analyze_end_with_the_line(tmp_path):
    rec = tmp_path / 'crawler.mcap'
    r = oddchain('run', 'crawler', '--transport', 'local', '--duration', '20', '--record', str(rec))
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith('  -> crawling at +') and 'the way its shape wave runs (+1): yes' in last, last
    a = oddchain('analyze', str(rec))
    assert a.returncode == 0, a.stderr
    again = a.stdout.strip().splitlines()[-1]                # the recording says what the run said
    assert again.startswith('  -> crawling at +') and again.split('; paper')[1] == last.split('; paper')[1], again
