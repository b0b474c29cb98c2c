"""The paper's qualitative facts, each from a real DDS run of its scenario (issue 6).

Truss (Fig. 3): static below the onset of self-snapping, snapping above it.
One-way waves (paper Fig. 2): in the unbuckled 22-vertex chain a kick of the middle vertex sends
the bending one way, and the way flips with the sign of ko; a passive chain's bump stays in place.
Crawler (Fig. 4a-c): it moves the way its shape wave runs, and both flip with the sign of ko.
Walker (Fig. 4g-h): at phi = 0 the two mirror-image kicks walk with opposite velocities (no net
motion on average); at phi > 0 both walk toward the lean. Kicks (Fig. S-Robustness): the crawler's
limit cycle returns to the same amplitude within 5 % after each kick. Response time (Methods): the
neighbour of a deflected unit reacts after the kick (its time against the 50 ms bound: ``bench response``).
"""
from __future__ import annotations

import pytest

from conftest import assert_no_leftovers, on_both_cores
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds

pytestmark = pytest.mark.integration

WAVE_DURATION = '2.0'          # [s]: the wave moves ~3 vertices in 2 s at ko = 34 mN m/rad


CRAWLER_DURATION = '20.0'      # [s]: ~5 snapping periods analysed at ko = 12 mN m/rad
WALKER_DURATION = '25.0'       # [s]: lowered over 2 s, then ~10 steps analysed
MIRROR_TOL = 0.05              # |v(+kick) + v(-kick)| / |v| at phi = 0 (mirror images)


def _dds(name: str, n_processes: int, **overrides: str) -> dict:
    out = run_dds(load(name, overrides), overrides, clock='lockstep', say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['tick_timeouts'] == 0, \
        {k: out.get(k) for k in ('launcher_exit_code', 'error', 'failed_node', 'launcher_events', 'tick_timeouts')}
    assert out['processes'] == n_processes
    assert 'error' not in out, out['error']
    assert_no_leftovers(out['pids'].values())
    return out


def test_truss_snaps_only_above_its_threshold_over_dds():
    """Fig. 3: static below the onset, self-snapping above it: ko/B = 0.22 and 0.24 on either side of
    the paper's 1/(2 sqrt 5) = 0.224 (ours 0.229: the report bisects it). 8 s runs: the local run's
    static truss at 0.22 has settled and the one at 0.24 snaps by then."""
    from oddchain_nodes.core.verdicts import PAPER_KO_C_OVER_B
    below, above = (_dds('truss', 5, ko=ko, duration='8') for ko in ('0.0044', '0.0048'))
    assert below['ko_over_b'] < PAPER_KO_C_OVER_B < above['ko_over_b']
    assert below['snapping'] is False and above['snapping'] is True, (below, above)
    assert above['snap_frequency_hz'] > 0 and below['snap_frequency_hz'] == 0


def _wave(ko: float) -> dict:
    return _dds('wave', 23, ko=str(ko), duration=WAVE_DURATION)


def test_wave_direction_flips_with_the_sign_of_ko_over_dds():
    plus, minus = _wave(0.034), _wave(-0.034)
    assert plus['kick_vertex'] == minus['kick_vertex'] == 11
    assert plus['wave_direction'] == -minus['wave_direction'] != 0, (plus, minus)
    # The bending goes to one side of the kick: most of it, not a small bias.
    assert abs(plus['wave_asymmetry']) > 0.5 and abs(minus['wave_asymmetry']) > 0.5
    assert plus['wave_asymmetry'] * minus['wave_asymmetry'] < 0


def test_passive_chain_bump_does_not_travel():
    passive = run_local(load('wave', {'ko': '0', 'duration': WAVE_DURATION})).summary
    assert passive['wave_direction'] == 0 and abs(passive['wave_asymmetry']) < 0.05, passive


def test_crawler_moves_the_way_its_shape_wave_runs_over_dds():
    plus = _dds('crawler', 7, ko='0.012', duration=CRAWLER_DURATION)
    minus = _dds('crawler', 7, ko='-0.012', duration=CRAWLER_DURATION)
    for run in (plus, minus):
        assert abs(run['velocity_m_s']) > 1e-3, run           # > 1 mm/s: it crawls
        assert run['shape_wave_direction'] == (1 if run['velocity_m_s'] > 0 else -1), run
    assert plus['shape_wave_direction'] == -minus['shape_wave_direction']


def test_walker_mirror_symmetric_at_zero_tilt_and_walks_toward_the_lean_over_dds():
    at0 = [_dds('walker', 7, tilt='0', initial_kick=k, duration=WALKER_DURATION) for k in ('1e-3', '-1e-3')]
    v0 = [r['velocity_m_s'] for r in at0]
    assert abs(v0[0] + v0[1]) <= MIRROR_TOL * max(abs(v0[0]), abs(v0[1])), v0
    # phi > 0 puts the foot at +x of the clamp: the chain leans toward -x, and walks there.
    for k in ('1e-3', '-1e-3'):
        tilted = _dds('walker', 7, tilt='0.1', initial_kick=k, duration=WALKER_DURATION)
        assert tilted['velocity_m_s'] < -2e-4, tilted           # toward the lean, > 0.2 mm/s


def test_crawler_limit_cycle_recovers_after_kicks_over_dds():
    out = _dds('crawler-kicks', 7)
    rows = out['kick_recovery']
    assert len(rows) == 3
    for r in rows:
        assert r['kick_dtheta_jump_rad'] > 0.1, r              # the kick really moved the chain
        assert r['recovered'] and abs(r['ratio'] - 1) <= 0.05, r
    assert out['all_recovered']


@pytest.mark.parametrize('clock', ['lockstep', 'realtime'])
def test_response_time_of_two_units_over_dds(clock):
    """The neighbour's command changes after the kick, not before: in lockstep in the kick's own tick
    (by construction), in realtime within the run. How long it takes in realtime against the paper's
    50 ms bound is a timing on a shared machine, so ``./oddchain bench response`` measures it
    (repeated runs, README Benchmarks), not this test: a fresh-clone CI run failed that bound once (2026-12-13),
    and single realtime runs here see message latencies of up to ~230 ms now and then."""
    overrides: dict = {}
    out = run_dds(load('response-time', overrides), overrides, clock=clock, say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['processes'] == 5, out
    assert_no_leftovers(out['pids'].values())
    assert out['kicks'] == 1 and out['response_observer'] == 2
    rt = out['response_time_s']
    assert rt is not None and 0 <= rt < 1.0, {k: out.get(k) for k in ('response_time_s', 'latency_ms', 'overruns')}
    assert isinstance(out['response_within_paper_bound'], bool)
    if clock == 'lockstep':
        assert rt == 0.0 and out['response_within_paper_bound']


def test_walker_window_has_the_papers_gait_locally():
    """The narrow window of README "Known gaps" / the report's walker_window.png (ko = 19 mN m/rad, foot
    mu = 0.15; chosen from a map, not the scenario's default): no net motion at phi = 0 for either
    kick, walking toward the lean at phi > 0, faster at the larger tilt. Local transport (the DDS
    lockstep run is the same run, tested above); pins the window so that a physics change that loses
    it is seen."""
    from oddchain_nodes.report import WALKER_WINDOW

    assert (0.019, 0.15) in WALKER_WINDOW
    runs = [(tilt, kick) for kick in ('1e-3', '-1e-3') for tilt in (0.0, 0.1, 0.2)]
    v = dict(zip(runs, on_both_cores(_window_velocity, runs)))     # six local runs, two at a time
    for kick in ('1e-3', '-1e-3'):
        assert abs(v[0.0, kick]) < 5e-5                    # < 0.05 mm/s: a step forward, an equal step back
        v1, v2 = v[0.1, kick], v[0.2, kick]
        assert v1 < -1e-4 and v2 < v1 - 1e-4, (v1, v2)     # toward the lean (-x), faster with phi


def _window_velocity(run: tuple) -> float:
    """The walker's velocity [m/s] in the window (ko = 19 mN m/rad, foot mu = 0.15) at (tilt, kick)."""
    from oddchain_nodes.report import WALKER_WINDOW_RUN
    tilt, kick = run
    s = run_local(load('walker', dict(WALKER_WINDOW_RUN, ko='0.019', friction_coefficient='0.15',
                                      tilt=str(tilt), initial_kick=kick))).summary
    assert not s.get('error'), s
    return s['velocity_m_s']


def test_in_the_walker_window_only_waves_led_from_the_foot_walk_locally():
    """Paper: "only waves leading from the foot result in a persistent walking gait". For ko > 0 waves
    amplify toward vertex 0 (the wave test above), which is the walker's clamped top: they lead from the
    foot. In the window (ko = 19 mN m/rad, mu = 0.15) that sign strokes and walks; the other rests in
    its lean. (At the scenario's 30 mN m/rad both signs walk: README, Known gaps.)"""
    wave = run_local(load('wave', {'ko': '0.034', 'duration': WAVE_DURATION})).summary
    assert wave['wave_direction'] == -1                    # toward vertex 0: the clamp of the walker
    from oddchain_nodes.report import WALKER_WINDOW_RUN

    def walker(ko):
        s = run_local(load('walker', dict(WALKER_WINDOW_RUN, ko=ko, friction_coefficient='0.15', tilt='0.2'))).summary
        assert not s.get('error'), s
        return s
    foot, clamp = walker('0.019'), walker('-0.019')
    assert foot['com_stroke_m'] > 5e-3 and foot['velocity_m_s'] < -1e-4, foot      # strokes, walks toward the lean
    assert clamp['com_stroke_m'] < 1e-3 and abs(clamp['velocity_m_s']) < 1e-5, clamp   # at rest
    assert clamp['gait'] == 'at rest' and foot['gait'] == 'stepping', (clamp, foot)


def test_a_chain_that_does_not_move_is_reported_at_rest_locally():
    """The walker at the paper's ko rests in its lean (README, Known gaps) and the crawler without
    activity lies still: no hinge swings by more than a one-count dither, so the gait is "at rest",
    with no frequency and no shape wave (an FFT of what is left finds 0.25 and 0.1 Hz), and the
    generic observables say so too (``at_rest``, no dominant frequency: the centre of mass's FFT reads
    0.26 and 2.3 Hz). With activity the crawler crawls."""
    from oddchain_nodes.core.analysis import REST_SWING_COUNTS
    from sim_bridge.encoder import counts_to_angle
    count = counts_to_angle(1)                # one count of the scenarios' 12-bit encoder [rad]
    lean = run_local(load('walker', {'ko': '0.00846'})).summary
    still = run_local(load('crawler', {'ko': '0'})).summary
    for s in (lean, still):
        assert s['gait'] == 'at rest' and s['frequency_hz'] == 0.0 and s['shape_wave_direction'] == 0, s
        assert s['hinge_swing_rad'] <= REST_SWING_COUNTS * count, s
        assert s['at_rest'] and s['dominant_frequency_hz'] == 0.0, s
    crawl = run_local(load('crawler', {})).summary
    assert crawl['gait'] == 'crawling' and crawl['hinge_swing_rad'] > 100 * count, crawl
    assert not crawl['at_rest'] and crawl['dominant_frequency_hz'] > 0, crawl
