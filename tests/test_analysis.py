"""Observables from synthetic trajectories (pure: no engine, no ROS)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from oddchain_nodes.core.analysis import REST_SWING_COUNTS, Trajectory, locomotion_observables
from sim_bridge.encoder import counts_to_angle

COUNT = counts_to_angle(1)      # one count of the 12-bit encoder [rad]


def _sliding_chain(v: float, amp: float, freq: float, duration: float = 30.0, dt: float = 0.01) -> Trajectory:
    """Three vertices drifting at v along x while swinging back and forth (amp, freq) [m/s, m, Hz]."""
    t = np.arange(0.0, duration, dt)
    x = v * t + amp * np.sin(2 * math.pi * freq * t + 1.5)
    pos = np.zeros((len(t), 3, 2))
    pos[:, :, 0] = x[:, None] + np.array([0.0, 0.075, 0.15])
    pos[:, :, 1] = 0.05
    zeros = np.zeros((len(t), 3))
    return Trajectory(t, pos, zeros, zeros, np.array([1.0, 0.0]))


def test_a_slow_back_and_forth_stroke_is_not_net_motion():
    # 1.5 strokes in the analysed half: a plain linear fit reads the swing as ~0.9 mm/s of walking.
    tr = _sliding_chain(v=0.0, amp=0.05, freq=0.1)
    w = tr.window()
    naive = np.polyfit(tr.t[w], tr.positions[w].mean(axis=1)[:, 0], 1)[0]
    assert abs(naive) > 5e-4
    assert abs(locomotion_observables(tr, (1.0, 0.0), 0.0, [0, 1, 2], COUNT)['velocity_m_s']) < 1e-4


def test_drift_under_a_stroke_is_measured():
    v = locomotion_observables(_sliding_chain(v=2e-3, amp=0.05, freq=0.1), (1.0, 0.0), 0.0, [0, 1, 2], COUNT)['velocity_m_s']
    assert abs(v - 2e-3) < 2e-4
    # No oscillation at all: the plain fit.
    v = locomotion_observables(_sliding_chain(v=-1e-3, amp=0.0, freq=0.1), (1.0, 0.0), 0.0, [0, 1, 2], COUNT)['velocity_m_s']
    assert abs(v + 1e-3) < 1e-9


def test_stroke_and_ground_slip_tell_stepping_in_place_from_sliding():
    # A swing of +-5 cm in place: a stroke of ~10 cm (5th-95th percentile of a sine: 2 x 0.988 amp).
    obs = locomotion_observables(_sliding_chain(v=0.0, amp=0.05, freq=0.5), (1.0, 0.0), 0.0, [0, 1, 2], COUNT)
    assert abs(obs['com_stroke_m'] - 2 * 0.05 * math.sin(0.45 * math.pi)) < 2e-3
    # No vertex below the ground line (y = 0.05 > 0): nothing slid on the ground, however it moved.
    assert obs['ground_slip_m'] == 0.0
    # On the ground (ground line above the vertices), drifting 1 mm/s over the analysed 15 s, no swing:
    # 3 vertices x 15 mm of slip, no stroke.
    obs = locomotion_observables(_sliding_chain(v=1e-3, amp=0.0, freq=0.5), (1.0, 0.0), 0.1, [0, 1, 2], COUNT)
    assert obs['com_stroke_m'] < 1e-9
    assert abs(obs['ground_slip_m'] - 3 * 15e-3) < 1e-4


def test_a_chain_whose_hinges_move_less_than_an_encoder_count_is_at_rest():
    # A bending wave along three hinges, the last lagging: crawling, its frequency and direction found.
    tr = _sliding_chain(v=0.0, amp=0.0, freq=0.5)
    t = tr.t
    bend = np.stack([np.sin(2 * math.pi * 0.25 * t - k) for k in range(3)], axis=1)
    pos = tr.positions.copy()
    pos[:, :, 1] = 0.05 + 0.01 * bend                    # the vertices swing across the chain with the bend

    def obs(amp_rad):
        return locomotion_observables(dataclasses.replace(tr, positions=pos, dtheta=amp_rad * bend),
                                      (1.0, 0.0), 0.1, [0, 1, 2], COUNT)     # on the ground (y < 0.1)
    moving = obs(10 * COUNT)
    assert moving['gait'] == 'crawling' and moving['hinge_swing_rad'] == pytest.approx(2 * 0.988 * 10 * COUNT, rel=0.01)
    assert moving['frequency_hz'] == pytest.approx(0.25, rel=0.02) and moving['shape_wave_direction'] == 1
    # The same shape at +-0.9 counts (a swing of 1.8): a one-count dither at most, rest, with no
    # frequency or wave; at +-1.1 counts it moves.
    assert obs(1.1 * COUNT)['gait'] == 'crawling'
    rest = obs(0.9 * COUNT)
    assert rest['gait'] == 'at rest' and rest['hinge_swing_rad'] < REST_SWING_COUNTS * COUNT
    assert rest['frequency_hz'] == 0.0 and rest['shape_wave_direction'] == 0
    # A chain at rest still reports how it slid (nothing here) and its other observables.
    assert rest['velocity_m_s'] == pytest.approx(0.0, abs=1e-12) and 'airborne_fraction' in rest


def test_the_generic_analysis_gives_a_resting_chain_no_frequency():
    """The centre of mass of a resting chain still has an FFT peak (here a transient decaying across the
    chain and a one-count dither of the hinges): with the encoder's count the generic observables
    call it at rest, with frequency 0, by the locomotion analysis's rule; a chain that moves keeps its
    frequency."""
    from oddchain_nodes.core.analysis import generic_observables
    tr = _sliding_chain(v=0.0, amp=0.0, freq=0.5)
    t = tr.t
    pos = tr.positions.copy()
    pos[:, :, 1] = 0.05 + 1e-4 * np.exp(-t / 20.0)[:, None]          # relaxing across the chain
    dither = np.stack([np.sign(np.sin(2 * math.pi * 0.69 * t + k)) for k in range(3)], axis=1)
    rest = dataclasses.replace(tr, positions=pos, dtheta=0.5 * COUNT * dither)
    assert generic_observables(rest)['dominant_frequency_hz'] > 0          # what the FFT finds
    obs = generic_observables(rest, encoder_count_rad=COUNT)
    assert obs['at_rest'] and obs['dominant_frequency_hz'] == 0.0
    assert obs['hinge_swing_rad'] == pytest.approx(COUNT)
    bend = np.stack([np.sin(2 * math.pi * 0.25 * t - k) for k in range(3)], axis=1)
    pos[:, :, 1] = 0.05 + 0.01 * bend
    moving = generic_observables(dataclasses.replace(tr, positions=pos, dtheta=10 * COUNT * bend), encoder_count_rad=COUNT)
    assert not moving['at_rest'] and moving['dominant_frequency_hz'] == pytest.approx(0.25, rel=0.02)
    assert 'at_rest' not in generic_observables(rest)      # no count given: not judged


def test_robust_growth_counts_a_build_up_not_a_late_spike():
    from oddchain_nodes.core.analysis import robust_growth
    n = 200
    ramp = 5.0 + 0.25 * np.arange(n)                    # a queue building up: +49.75 ms over the run
    assert abs(robust_growth(ramp) - 0.25 * (n - 1)) < 1e-9
    rng = np.random.default_rng(3)
    flat = 5.0 + rng.normal(0.0, 1.0, n)
    spiky = flat.copy()
    spiky[-20:] += 40.0                                  # the last 10 % of frames late by 40 ms
    assert abs(robust_growth(flat)) < 2.0
    assert robust_growth(spiky) < 10.0                   # the quartile medians would read ~40 ms
    assert robust_growth([1.0, 2.0]) == 0.0


def test_saturated_fraction_counts_the_motor_ticks_at_tau_max_in_the_analysis_window():
    from oddchain_nodes.core.analysis import generic_observables
    tr = _sliding_chain(v=0.0, amp=0.0, freq=0.1, duration=10.0)
    w = tr.window()
    n = len(tr.t) - w.start
    tr.torques[:, 0] = 0.012                       # at the saturation all the time (also before the window)
    tr.torques[w.start:w.start + n // 4, 1] = -0.012   # a quarter of the window, the other sign
    tr.torques[w.start + n // 4:, 1] = 0.011999        # just below it: not saturated
    assert generic_observables(tr, 0.012, [0, 1])['saturated_fraction'] == (n + n // 4) / (2 * n)
    assert generic_observables(tr, 0.012, [2])['saturated_fraction'] == 0.0
    assert generic_observables(tr, 0.012)['saturated_fraction'] == (n + n // 4) / (3 * n)
    assert 'saturated_fraction' not in generic_observables(tr)


def test_saturated_fraction_follows_a_scheduled_tau_max():
    """A scheduled set of tau_max changes the bound the fraction is counted against, from its tick on."""
    from oddchain_nodes.core.analysis import generic_observables
    from oddchain_nodes.core.local_run import tau_max_series
    from oddchain_nodes.core.scenario import ScheduleEvent, load
    scn = dataclasses.replace(load('wave', {'duration': '10.0'}), schedule=[ScheduleEvent(7.5, 'set', {'tau_max': 0.006})])
    tr = _sliding_chain(v=0.0, amp=0.0, freq=0.1, duration=10.0)
    bound = tau_max_series(scn, tr.t)
    assert np.all(bound[tr.t < 7.5 - 1e-9] == scn.chain.tau_max) and np.all(bound[tr.t >= 7.5 - 1e-9] == 0.006)
    w = tr.window()
    late = tr.t >= 7.5 - 1e-9
    tr.torques[:, 0] = 0.006                           # at the new bound throughout: saturated only after 7.5 s
    share = float(np.mean(late[w]))
    assert 0.4 < share < 0.6
    assert generic_observables(tr, bound, [0])['saturated_fraction'] == share
    assert generic_observables(tr, scn.chain.tau_max, [0])['saturated_fraction'] == 0.0


def test_kick_recovery_of_a_run_stopped_early_counts_only_the_kicks_it_saw():
    """crawler-kicks stopped at 36 s (Ctrl-C; or a realtime run kicked by hand): the kick at 46 s never
    happened, and the recovery after the one at 33 s ends where the run does (a 3 s window, not 6 s
    that would reach back before the kick). Synthetic steady limit cycle: both kicks recover."""
    from sim_bridge.physics import ChainEngine
    from oddchain_nodes.core.local_run import kick_vertex, scenario_observables
    from oddchain_nodes.core.scenario import load
    scn = load('crawler-kicks')
    eng = ChainEngine(scn.chain, backend='numpy')
    t = np.arange(0.0, 36.0, 0.01)
    n = scn.chain.n_vertices
    dtheta = np.zeros((len(t), n))
    dtheta[:, 1:-1] = 0.3 * np.sin(2 * np.pi * 0.25 * t)[:, None]
    pos = np.zeros((len(t), n, 2))
    pos[:, :, 0] = np.arange(n) * scn.chain.arm_length
    tr = Trajectory(t, pos, dtheta, np.zeros((len(t), n)), np.array([1.0, 0.0]))
    out = scenario_observables(scn, tr, eng, kick_vertex(scn, eng))
    rows = out['kick_recovery']
    assert [r['t_kick_s'] for r in rows] == [20.0, 33.0]
    assert out['recovery_window_s'] == pytest.approx(36.0 - 0.01 - 33.0)
    assert out['all_recovered'], rows
    # A recording that joined at 25 s (oddchain record): the kick at 20 s has no 'before' in it, and
    # the window before the one at 33 s starts no earlier than the recording (8 s, not the 13 s gap).
    late = t >= 25.0
    out = scenario_observables(scn, Trajectory(t[late], pos[late], dtheta[late], np.zeros((late.sum(), n)),
                                               np.array([1.0, 0.0])), eng, kick_vertex(scn, eng))
    assert [r['t_kick_s'] for r in out['kick_recovery']] == [33.0]
    assert out['recovery_window_s'] == pytest.approx(36.0 - 0.01 - 33.0)
    assert out['all_recovered'] and out['kick_recovery'][0]['amplitude_before_rad'] > 0.2


def test_truss_figures_are_labelled_with_the_ko_in_force_and_a_change_in_the_window_is_named():
    """A schedule that changes ko: ko_over_b is the final ko's (it was the scenario's, 0 for a ko
    switched on during the run), and a change inside the analysis window is named."""
    from sim_bridge.physics import ChainEngine
    from oddchain_nodes.core.analysis import value_in_force
    from oddchain_nodes.core.local_run import kick_vertex, scenario_observables, setting_series
    from oddchain_nodes.core.scenario import ScheduleEvent, load
    assert list(value_in_force(1.0, [(0.5, 2.0), (0.5, 3.0), (1.0, 4.0)], [0.0, 0.5, 0.99, 1.0])) == [1.0, 3.0, 3.0, 4.0]
    t = np.arange(0.0, 10.0, 0.01)
    n = 4
    dtheta = np.zeros((len(t), n))
    dtheta[:, 1] = dtheta[:, 2] = 0.3 * np.sin(2 * np.pi * 1.5 * t)
    pos = np.zeros((len(t), n, 2))
    pos[:, :, 0] = np.arange(n) * 0.075
    tr = Trajectory(t, pos, dtheta, np.zeros((len(t), n)), np.array([1.0, 0.0]))
    for t_set, changed in ((1.0, False), (9.0, True)):       # before the window (its last half), inside it
        scn = dataclasses.replace(load('truss', {'ko': '0'}), schedule=[ScheduleEvent(t_set, 'set', {'ko': 6e-3})])
        assert setting_series(scn, 'ko', [0.0, t_set, 9.99]).tolist() == [0.0, 6e-3, 6e-3]
        eng = ChainEngine(scn.chain, backend='numpy')
        out = scenario_observables(scn, tr, eng, kick_vertex(scn, eng))
        assert out['ko_over_b'] == pytest.approx(6e-3 / scn.chain.mean_b)
        assert out.get('changed_in_analysis_window') == (['ko'] if changed else None)


def test_a_tick_a_signal_cut_short_is_dropped_from_the_record():
    """A signal can stop ``Recording.add`` between its appends: the ticks recorded whole are kept and the
    trajectory is built from them (the ragged lists made the bridge's summary raise)."""
    from oddchain_nodes.core.local_run import Recording
    rec = Recording()
    for k in range(3):
        rec.add(0.01 * k, np.zeros((2, 2)) + k, np.zeros(2) + k, np.ones(2) * k)
    rec.t.append(0.03)                         # tick 3: its time recorded, then the signal
    rec.positions.append(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        rec.trajectory([1.0, 0.0])
    rec.drop_partial_tick()
    tr = rec.trajectory([1.0, 0.0])
    assert len(rec.t) == len(rec.positions) == len(rec.dtheta) == len(rec.torques) == 3
    assert tr.t.tolist() == [0.0, 0.01, 0.02] and tr.torques[-1].tolist() == [2.0, 2.0]
