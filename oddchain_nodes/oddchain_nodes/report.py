"""``oddchain report OUT_DIR``: rerun the paper's experiments and set our numbers beside the paper's.

What it runs (``--transport local``: the same engine and torque law as the DDS emulation, which
the lockstep tests show to agree to 1e-9 rad; sweeps of hundreds of runs stay in seconds):

* truss (Fig. 3): for B = 20, 8.5 and 6.8 mN m/rad, the onset ko_c by bisection on "snapping",
  the snapping frequency on a ko grid, the exponent of omega ~ (ko - ko_c)^beta fitted close to
  onset, and the collapse of omega Gamma/B vs ko/B; the phase diagram in (ko, strain) for B = 20.
* buckled chain (Fig. 1): one recorded run analysed from its MCAP recording like a lab run
  (Fourier modes a_1/a_2 and their phase, torque kymograph, the analyze plots).
* one-way waves (Fig. 2): the 22-vertex chain kicked in the middle for both signs of ko.
* crawler (Fig. 4a-d): velocity, snapping frequency and gait (crawling / bouncing) on a ko grid, and
  the direction of motion against the direction of the shape wave for both signs of ko.
* walker (Fig. 4g-h): walking velocity on a grid of tilts phi, each from both signs of the initial
  kick (at phi = 0 the two are mirror images); and why it differs from the paper: on the free rail,
  the stroke and speed on a ko grid at phi = 0 and 0.2 (from which ko the chain moves at all), and
  at the paper's ko on a rail that holds (rail friction), the speed, stroke and foot slip vs phi.
  Which sign of ko walks (WALKER_SIGNS: in the window and at the scenario's ko, both signs): the paper
  says only waves leading from the foot walk.
  All walker runs use the scenario's stick velocity of 1e-4 m/s, so that creep of the regularised
  friction cannot pass for walking.
  And the linear stability of the static lean the free-rail chain settles into, in the second,
  rigid-arm model of ``sim_bridge/physics/standing.py`` (started from the engine's lean): its leading
  eigenvalue on a ko grid, the ko at which it turns unstable vs the hinge damping and for single
  changes of the other parameters.
* recovery after kicks (Fig. S-Robustness): the crawler kicked three times.
* follower forces (SI Sec. 5): the pinned truss driven by follower forces instead of odd torques.
* digger (Fig. 4f): the hole left in a granular bed for both signs of ko and without motors (and for
  both signs in shallower beds, DIGGER_DEPTH_BEADS), over
  DIGGER_SEEDS initial packings each.

Results are cached in OUT_DIR/results.json keyed by the settings and the code revision; a second
run with ``--reuse`` only rewrites the figures and the Markdown. Each experiment (SECTIONS) is saved
in OUT_DIR/partial.json as it ends, so that an interrupted report started again at the same clean
revision goes on with the next one.

Parallel runs: the runs are independent (each a fresh engine with fixed seeds), so each experiment
hands its runs as one batch to :func:`_map`, which spreads them over ``--jobs`` worker processes
(default: one per core) and returns the results in order; the results are the same as one process
gives (tested by comparing the two). The truss onset's bisection is serial within one material; the
three materials' bisections step together, one run each per step.
The workers ignore Ctrl-C; the report terminates them.
"""
from __future__ import annotations

import json
import math
import multiprocessing
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np

from .core.local_run import run_local
from .core.scenario import load
from .core.verdicts import PAPER_KO_C_OVER_B

CEP_KO_C_OVER_B = PAPER_KO_C_OVER_B             # paper Methods Sec. 2: critical exceptional point
PAPER_EXPONENT = 0.5                            # omega ~ sqrt(ko - ko_c)
TRUSS_MATERIALS = (('silicone', 20e-3), ('digital-8.5', 8.5e-3), ('digital-6.8', 6.8e-3))
TRUSS_DURATION = '30'                           # [s], as in the paper's protocol (30 s per ko)
ONSET_RESOLUTION = 1e-3                         # bisection stops at this width in ko/B
EXPONENT_DELTAS = (0.01, 0.02, 0.04, 0.08)      # ko/B - ko_c/B used for the exponent fit
KO_GRID = [round(0.10 + 0.02 * i, 2) for i in range(21)]         # ko/B from 0.10 to 0.50
STRAINS = (0.01, 0.02, 0.04, 0.06, 0.08)
WAVE_KO = 0.034                                 # [N m/rad], paper Methods "Unbuckled chain"
CRAWLER_KO = (0.006, 0.008, 0.010, 0.012, 0.015, 0.020, 0.030, 0.040, 0.060)   # [N m/rad]
WALKER_TILT = (-0.2, -0.1, 0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)               # phi [rad]
PAPER_WALKER_KO = 0.00846                       # [N m/rad], paper Methods "Walking experiments"
WALKER_REGIME_KO = (0.00846, 0.012, 0.015, 0.017, 0.019, 0.022, 0.025, 0.030, 0.042)   # [N m/rad]
WALKER_REGIME_TILT = (0.0, 0.2)                 # phi [rad]
WALKER_HELD_RAIL = 0.1                          # [N] rail friction at which the rail holds (README)
WALKER_HELD_TILT = (0.0, 0.1, 0.2, 0.3)         # phi [rad]
WALKER_REGIME_RUN = {'duration': '120'}
WALKER_MOVES_STROKE = 5e-3                      # [m]: a centre-of-mass stroke above this is motion
# The window where our walker has the paper's gait (README, Known gaps): just above the onset of the
# stepping cycle, with a slippery foot; (ko [N m/rad], mu) and the contrast with the scenario's mu = 1.
WALKER_WINDOW = ((0.0185, 0.15), (0.019, 0.15), (0.0195, 0.15), (0.019, 1.0))
WALKER_WINDOW_TILT = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)    # phi [rad]
WALKER_WINDOW_RUN = {'duration': '150'}
# Which sign of ko walks (paper: "only waves leading from the foot result in a persistent walking gait"):
# both signs in the window and at the scenario's ko; (|ko| [N m/rad], foot mu, run overrides).
WALKER_SIGNS = ((0.019, 0.15, WALKER_WINDOW_RUN), (0.030, 1.0, {}))
WALKER_SIGNS_TILT = (0.0, 0.1, 0.2)             # phi [rad]
# Linear stability of the walker's lean in the rigid-arm model (sim_bridge/physics/standing.py): on a ko
# grid at phi = 0.1, for the scenario's hinge damping and others, and the onset for single-parameter changes.
WALKER_STABILITY_TILT = 0.1                     # phi [rad]
WALKER_STABILITY_KO = tuple(round(0.0005 * i, 4) for i in range(1, 81))       # 0.5 ... 40 mN m/rad
WALKER_STABILITY_GAMMA = (1.5e-3, 2e-3, 2.5e-3, 3e-3, 4e-3, 5e-3, 6e-3, 7.38e-3, 9e-3, 11e-3)  # [N m s/rad]
WALKER_STABILITY_VARIANTS = (('friction_coefficient', 0.0), ('friction_coefficient', 0.15), ('gravity', 0.1),
                             ('gravity', 0.25), ('mass', 0.1), ('mass', 0.3), ('contact_stiffness', 100.0),
                             ('contact_stiffness', 1000.0), ('ground_strain', 0.15), ('ground_strain', 0.3),
                             ('clamp_anchor', False))
WALKER_STABILITY_TILTS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)   # phi [rad]: the onset vs the tilt
WALKER_STABILITY_SETTLE_S = 60.0               # [s] engine run whose final shape starts the continuation
FOLLOWER_FORCES = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, -0.1, -0.3, -1.0, -3.0, -10.0)  # [N]
DIGGER_KO = (0.0423, -0.0423, 0.0)            # [N m/rad]: saturated, both signs, and passive
DIGGER_SEEDS = (0, 1, 2, 3)                     # initial packings of the bed
# Shallower beds than the scenario's (400 beads, 7.7 cm), same box and protocol, both signs of ko.
DIGGER_DEPTH_BEADS = (100, 200, 300)


# ---------------------------------------------------------------------------- parallel runs
_POOL: Optional[multiprocessing.pool.Pool] = None


@contextmanager
def worker_pool(jobs: int) -> Iterator[None]:
    """Run the batches of :func:`_map` in ``jobs`` worker processes (1: in this process)."""
    global _POOL
    from .launcher import worker_signals
    if jobs < 1:
        from sim_bridge.physics import ParameterError
        raise ParameterError(f'--jobs = {jobs} is not allowed: >= 1')
    if jobs == 1:
        yield
        return
    with multiprocessing.Pool(jobs, initializer=worker_signals) as pool:    # leaving it terminates them
        _POOL = pool
        try:
            yield
        finally:
            _POOL = None


def _map(func: Callable, items: list, tick: Callable[[], None]) -> list:
    """``[func(x) for x in items]``, over the worker pool when there is one; ``tick`` per result."""
    out = []
    for r in (_POOL.imap(func, items) if _POOL is not None else map(func, items)):
        tick()
        out.append(r)
    return out


def _summary_of(job: tuple) -> dict:
    """A worker's run: (scenario, overrides, keys) -> the run's summary, only ``keys`` if given."""
    scenario, overrides, keys = job
    s = run_local(load(scenario, overrides)).summary
    return _keep(s, *keys) if keys else s


def _truss_overrides(material: str, ko_over_b: float, b: float, strain: float = 0.04) -> dict:
    return {'material': material, 'ko': str(ko_over_b * b), 'strain': str(strain), 'duration': TRUSS_DURATION}


def _truss_jobs(material: str, b: float, ratios, strain: float = 0.04) -> list[tuple]:
    return [('truss', _truss_overrides(material, r, b, strain), None) for r in ratios]


def truss_onsets(materials, tick: Callable[[], None]) -> list[float]:
    """ko_c/B of each (material, B) by bisection on "snapping" to ONSET_RESOLUTION: the materials'
    bisections step together, so that each step's runs (one per material) go to the workers at once."""
    def snapping(points) -> list[bool]:
        jobs = [('truss', _truss_overrides(m, r, b), ('snapping',)) for (m, b), r in points]
        return [bool(s['snapping']) for s in _map(_summary_of, jobs, tick)]
    lo, hi = 0.10, 0.50
    ends = snapping([(mb, r) for mb in materials for r in (lo, hi)])
    for (material, _b), at_lo, at_hi in zip(materials, ends[0::2], ends[1::2]):
        if at_lo or not at_hi:
            raise RuntimeError(f'truss {material}: no static-to-snapping transition in ko/B in [{lo}, {hi}]')
    brackets = [(lo, hi)] * len(materials)
    while brackets[0][1] - brackets[0][0] > ONSET_RESOLUTION:
        mids = [0.5 * (a + b) for a, b in brackets]
        brackets = [(a, mid) if snaps else (mid, b)
                    for (a, b), mid, snaps in zip(brackets, mids, snapping(list(zip(materials, mids))))]
    return [0.5 * (a + b) for a, b in brackets]


def truss_series(material: str, b: float, ko_c: float, tick: Callable[[], None]) -> dict:
    """The truss of one material around its onset ``ko_c`` [ko/B]: the ko grid and the exponent's points."""
    runs = _map(_summary_of, _truss_jobs(material, b, list(KO_GRID) + [ko_c + d for d in EXPONENT_DELTAS]), tick)
    grid = [{'ko_over_b': r, 'ko_nm_per_rad': r * b, 'snapping': bool(s['snapping']),
             'snap_frequency_hz': s['snap_frequency_hz'], 'omega_gamma_over_b': s['omega_gamma_over_b']}
            for r, s in zip(KO_GRID, runs)]
    om = [s['omega_gamma_over_b'] for s in runs[len(KO_GRID):]]
    exponent, amp = float('nan'), 0.0
    if all(o > 0 for o in om):         # all snap: fit the exponent, and the sqrt law's amplitude
        x, y = np.log(EXPONENT_DELTAS), np.log(om)
        exponent = float(np.polyfit(x, y, 1)[0])
        amp = float(np.exp(np.mean(y - PAPER_EXPONENT * x)))
    return {'material': material, 'hinge_stiffness': b, 'ko_c_over_b': ko_c, 'ko_c_nm_per_rad': ko_c * b,
            'exponent': exponent, 'sqrt_law_amplitude': amp, 'grid': grid,
            'exponent_points': [{'delta': d, 'omega_gamma_over_b': o} for d, o in zip(EXPONENT_DELTAS, om)]}


def phase_diagram(tick: Callable[[], None]) -> list[dict]:
    material, b = TRUSS_MATERIALS[0]
    points = [(strain, r) for strain in STRAINS for r in KO_GRID[:16]]
    runs = _map(_summary_of, [job for strain in STRAINS for job in _truss_jobs(material, b, KO_GRID[:16], strain)], tick)
    return [{'strain': strain, 'ko_over_b': r, 'snapping': bool(s['snapping']),
             'omega_gamma_over_b': s['omega_gamma_over_b']} for (strain, r), s in zip(points, runs)]


def buckled_chain(out_dir: Path, tick: Callable[[], None]) -> dict:
    from .core.mcap_io import read_recording
    from .core.recording_analysis import analyze, public, write_plots
    from .dds_run import run_metadata
    from .local_record import record_local
    scn = load('buckled-chain', {})
    tick()
    res = run_local(scn)
    path = out_dir / 'buckled-chain.mcap'
    record_local(path, scn, res, run_metadata(scn, {}, 'lockstep'))
    result = analyze(read_recording(path))
    figs = [p.name for p in write_plots(result, out_dir / 'buckled-chain')]
    modes = result['_modes']
    w = result['_trajectory'].window()
    a1, a2 = modes[w, 0] - modes[w, 0].mean(), modes[w, 1] - modes[w, 1].mean()
    f1, f2 = np.fft.rfft(a1 * np.hanning(len(a1))), np.fft.rfft(a2 * np.hanning(len(a2)))
    k = int(np.argmax(np.abs(f1[1:]))) + 1
    phase = float(np.degrees(np.angle(f2[k] / f1[k])))
    pub = public(result)
    return {'analysis': pub, 'a1_a2_phase_deg': phase, 'figures': figs, 'recording': path.name}


def _wave(ko: float) -> dict:
    res = run_local(load('wave', {'ko': str(ko)}))
    return {'summary': {k: v for k, v in res.summary.items() if k.startswith('wave') or k == 'kick_vertex'},
            'dtheta': np.asarray(res.recording.dtheta).tolist(), 't': list(res.recording.t)}


def waves(tick: Callable[[], None]) -> dict:
    kos = (WAVE_KO, -WAVE_KO)
    return {f'{ko:+.3f}': w for ko, w in zip(kos, _map(_wave, kos, tick))}


def _keep(summary: dict, *keys: str) -> dict:
    return {k: summary[k] for k in keys if k in summary}


LOCOMOTION_KEYS = ('velocity_m_s', 'velocity_bl_s', 'airborne_fraction', 'gait', 'frequency_hz',
                   'shape_wave_direction', 'shape_wave_phase_rad', 'com_stroke_m', 'ground_slip_m',
                   'saturated_fraction', 'error')


def crawler(tick: Callable[[], None]) -> dict:
    kos = CRAWLER_KO + (-0.012,)
    runs = _map(_summary_of, [('crawler', {'ko': str(ko)}, LOCOMOTION_KEYS) for ko in kos], tick)
    return {'grid': [dict(ko_nm_per_rad=ko, **s) for ko, s in zip(kos, runs)]}


def _tilt_grids(tick: Callable[[], None], tilts, settings: list[dict]) -> list[list[dict]]:
    """The walker at each tilt from both initial kicks, for each dict of scenario overrides in
    ``settings`` (one batch of runs); each row has the two summaries and their mean velocity (at
    phi = 0 the kicks are mirror images)."""
    keys = [(i, phi, sign) for i in range(len(settings)) for phi in tilts for sign in (1, -1)]
    jobs = [('walker', dict({k: str(v) for k, v in settings[i].items()}, tilt=str(phi),
                            initial_kick=str(sign * 1e-3)), LOCOMOTION_KEYS) for i, phi, sign in keys]
    runs = dict(zip(keys, _map(_summary_of, jobs, tick)))
    grids = []
    for i in range(len(settings)):
        grid = []
        for phi in tilts:
            row = {'tilt_rad': phi, 'kick+1': runs[i, phi, 1], 'kick-1': runs[i, phi, -1]}
            row['velocity_mean_m_s'] = 0.5 * (row['kick+1']['velocity_m_s'] + row['kick-1']['velocity_m_s'])
            grid.append(row)
        grids.append(grid)
    return grids


#: [m/s] the report gives walking speeds to 0.01 mm/s: a speed that grows by less from one tilt to
#: the next has not grown in its tables (the window's 18.5 mN m/rad "grew" by round-off from
#: 0.000 to 0.000 mm/s between phi = 0 and 0.05, and its summary said "growing up to 0.05 rad").
SPEED_RESOLUTION_M_S = 1e-5


def _increasing_up_to(grid: list[dict]) -> float:
    """The largest phi >= 0 up to which the mean speed toward the lean grows, by at least
    SPEED_RESOLUTION_M_S, at every step of the grid. Toward the lean: phi > 0 puts the foot at +x of
    the clamp, so the chain leans toward -x."""
    pos = [r for r in grid if r['tilt_rad'] >= 0]
    up_to = pos[0]['tilt_rad']
    for a, b in zip(pos, pos[1:]):
        if -b['velocity_mean_m_s'] < -a['velocity_mean_m_s'] + SPEED_RESOLUTION_M_S:
            break
        up_to = b['tilt_rad']
    return up_to


def walker(tick: Callable[[], None]) -> dict:
    grid = _tilt_grids(tick, WALKER_TILT, [{}])[0]
    scn = load('walker', {})
    return {'grid': grid, 'ko_nm_per_rad': float(scn.chain.ko), 'stick_velocity_m_s': float(scn.chain.stick_velocity),
            'increasing_with_phi': _increasing_up_to(grid) == WALKER_TILT[-1],
            'regimes': walker_regimes(tick), 'window': walker_window(tick),
            'signs': walker_signs(tick, float(scn.run['duration'])),
            'stability': walker_stability(tick)}


def walker_signs(tick: Callable[[], None], default_s: float) -> dict:
    """v(phi), both kicks, for +ko and -ko at each setting of WALKER_SIGNS: which sign of the wave walks
    (``default_s``: the scenario's duration, for a setting that does not set one)."""
    settings = [(sign * ko, mu, run) for ko, mu, run in WALKER_SIGNS for sign in (1, -1)]
    grids = _tilt_grids(tick, WALKER_SIGNS_TILT, [dict(run, ko=ko, friction_coefficient=mu) for ko, mu, run in settings])
    rows = [{'ko_nm_per_rad': ko, 'friction_coefficient': mu, 'duration_s': float(run.get('duration', default_s)),
             'grid': grid, 'moves': any(g[k]['com_stroke_m'] > WALKER_MOVES_STROKE for g in grid
                                        for k in ('kick+1', 'kick-1'))}
            for (ko, mu, run), grid in zip(settings, grids)]
    return {'rows': rows, 'moves_stroke_m': WALKER_MOVES_STROKE}


def walker_window(tick: Callable[[], None]) -> dict:
    """v(phi) at the (ko, mu) of WALKER_WINDOW, both kicks."""
    grids = _tilt_grids(tick, WALKER_WINDOW_TILT, [dict(ko=ko, friction_coefficient=mu, **WALKER_WINDOW_RUN)
                                                   for ko, mu in WALKER_WINDOW])
    rows = [{'ko_nm_per_rad': ko, 'friction_coefficient': mu, 'grid': grid,
             'at_zero_tilt_m_s': max(abs(grid[0][k]['velocity_m_s']) for k in ('kick+1', 'kick-1')),
             'increasing_up_to_rad': _increasing_up_to(grid)} for (ko, mu), grid in zip(WALKER_WINDOW, grids)]
    return {'rows': rows, 'run': WALKER_WINDOW_RUN}


def walker_regimes(tick: Callable[[], None]) -> dict:
    """Free rail: stroke and speed vs ko; held rail at the paper's ko: speed, stroke, foot slip vs phi."""
    def job(**ov) -> tuple:
        return 'walker', dict(WALKER_REGIME_RUN, **{k: str(v) for k, v in ov.items()}), LOCOMOTION_KEYS
    free_at = [(ko, phi) for phi in WALKER_REGIME_TILT for ko in WALKER_REGIME_KO]
    runs = _map(_summary_of, [job(ko=ko, tilt=phi) for ko, phi in free_at]
                + [job(ko=PAPER_WALKER_KO, tilt=phi, slide_friction=WALKER_HELD_RAIL) for phi in WALKER_HELD_TILT], tick)
    free = [dict(ko_nm_per_rad=ko, tilt_rad=phi, **s) for (ko, phi), s in zip(free_at, runs)]
    held = [dict(tilt_rad=phi, **s) for phi, s in zip(WALKER_HELD_TILT, runs[len(free_at):])]
    moving = [r['ko_nm_per_rad'] for r in free if r['tilt_rad'] == 0 and r['com_stroke_m'] > WALKER_MOVES_STROKE]
    return {'free_rail': free, 'held_rail': held, 'held_rail_friction_n': WALKER_HELD_RAIL,
            'paper_ko_nm_per_rad': PAPER_WALKER_KO, 'run': WALKER_REGIME_RUN,
            'free_rail_moves_from_ko': min(moving) if moving else None,
            'held_rail_max_slip_m': max(r['ground_slip_m'] for r in held)}


def _stability_scan(ov: dict) -> tuple[list, float]:
    """A worker's job: the engine settles the walker (tilt WALKER_STABILITY_TILT unless ``ov`` sets it) at
    the paper's ko, then the rigid-arm model follows that lean over WALKER_STABILITY_KO; (rows, Gamma)."""
    from .stability import settle_and_scan
    ov = {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in ov.items()}
    scn = load('walker', {'tilt': str(WALKER_STABILITY_TILT), **ov})
    rows, _ = settle_and_scan(scn, PAPER_WALKER_KO, WALKER_STABILITY_KO, WALKER_STABILITY_SETTLE_S)
    return rows, scn.chain.hinge_damping


def walker_stability(tick: Callable[[], None]) -> dict:
    """The lean's leading eigenvalue vs ko (rigid-arm model, started from the engine's lean at the
    paper's ko), the onset of its instability vs the hinge damping, and for single-parameter changes."""
    from sim_bridge.physics.standing import onset
    mu_w = WALKER_WINDOW[1][1]          # against the tilt at the window's foot friction (walker_window.png)
    settings = ([{}] + [{'hinge_damping': g} for g in WALKER_STABILITY_GAMMA]
                + [{name: value} for name, value in WALKER_STABILITY_VARIANTS]
                + [{'tilt': phi, 'friction_coefficient': mu_w} for phi in WALKER_STABILITY_TILTS])
    scans = iter(_map(_stability_scan, settings, tick))

    def on(rows) -> dict:
        o = onset(rows)
        at = next(r for r in rows if r.ko == PAPER_WALKER_KO)
        return {'onset_ko_nm_per_rad': o[0] if o else None, 'onset_omega_per_s': o[1] if o else None,
                'leading_at_paper_ko_per_s': at.leading.real if at.converged else None,
                'converged': all(r.converged for r in rows)}
    rows, gamma0 = next(scans)
    base = dict(on(rows), hinge_damping=gamma0,
                rows=[{'ko_nm_per_rad': r.ko, 're_per_s': r.leading.real, 'im_per_s': abs(r.leading.imag),
                       'dtheta_rad': [float(x) for x in r.dtheta], 'converged': r.converged} for r in rows])
    gammas = [dict(on(next(scans)[0]), hinge_damping=g) for g in WALKER_STABILITY_GAMMA]
    variants = [dict(on(next(scans)[0]), parameter=name, value=value) for name, value in WALKER_STABILITY_VARIANTS]
    tilts = [dict(on(next(scans)[0]), tilt_rad=phi, friction_coefficient=mu_w) for phi in WALKER_STABILITY_TILTS]
    # The hinge damping at which the onset comes down to the paper's ko (first crossing on the grid).
    g_paper = None
    pts = [(g['hinge_damping'], g['onset_ko_nm_per_rad']) for g in gammas if g['onset_ko_nm_per_rad']]
    for (g1, k1), (g2, k2) in zip(pts, pts[1:]):
        if k1 <= PAPER_WALKER_KO < k2:
            g_paper = g1 + (PAPER_WALKER_KO - k1) / (k2 - k1) * (g2 - g1)
            break
    return {'tilt_rad': WALKER_STABILITY_TILT, 'paper_ko_nm_per_rad': PAPER_WALKER_KO, 'base': base,
            'gamma': gammas, 'variants': variants, 'tilts': tilts, 'gamma_for_paper_onset': g_paper,
            'window_ko_nm_per_rad': sorted({ko for ko, mu in WALKER_WINDOW if mu == mu_w})}


def kicks(tick: Callable[[], None]) -> dict:
    tick()
    res = run_local(load('crawler-kicks', {}))
    s = res.summary
    d = np.asarray(res.recording.dtheta)
    return {'summary': _keep(s, 'kick_recovery', 'all_recovered', 'recovery_window_s', 'velocity_m_s'),
            't': list(res.recording.t), 'dtheta': d[:, 1:5].tolist()}


def follower(tick: Callable[[], None]) -> dict:
    """The follower truss per force, each beside the rigid-arm four-bar analysis (physics/fourbar.py):
    its rest points, and how far the engine's final shape is from the nearest stable one [l0]."""
    runs = _map(_follower_one, FOLLOWER_FORCES, tick)
    rows = [r[0] for r in runs]
    _, work, zeros, k_over_b = runs[-1]
    return {'grid': rows, 'rigid_work_per_turn_l0': work, 'rigid_force_sign_changes': zeros,
            'arm_stiffness_k_l0sq_over_b': k_over_b}


def _follower_one(fa: float) -> tuple[dict, float, int, float]:
    """A worker's job: the follower truss at force ``fa`` [N] beside the four-bar analysis; (row, work
    per turn, sign changes of the generalised force, k l0^2 / B)."""
    from sim_bridge.physics.fourbar import balance, flat_jacobian
    scn = load('follower', {'follower_force': str(fa)})
    run = run_local(scn)
    c = scn.chain
    f = fa * c.arm_length / c.hinge_stiffness                    # F l0 / B
    rigid = balance(c.strain, f)
    k_over_b = c.k_bond * c.arm_length ** 2 / c.hinge_stiffness
    J = flat_jacobian(c.strain, f, k_over_b, c.hinge_damping / (c.substrate_friction * c.arm_length ** 2))
    flat = np.linalg.eigvals(J)
    pos = np.asarray(run.recording.positions[-1]).reshape(-1, 2) if run.recording.positions else None
    gap = (min(float(np.abs(st - (pos - pos[0]) / c.arm_length).max()) for st in rigid.stable)
           if pos is not None and rigid.stable else None)
    row = dict(follower_force_n=fa, **_keep(run.summary, 'snapping', 'snap_frequency_hz',
                                            'theta_s_peak_to_peak_rad', 'theta_s_mean_rad', 'error'),
               rigid_rest_points=rigid.rest_points, rigid_stable=len(rigid.stable), rest_gap_l0=gap,
               flat_coupling_product=float(J[0, 1] * J[1, 0]),
               flat_max_imag_per_s=float(np.abs(flat.imag).max() * c.hinge_stiffness
                                         / (c.substrate_friction * c.arm_length ** 2)))
    return row, rigid.work_per_turn, rigid.force_sign_changes, k_over_b


def _digger_one(job: tuple) -> dict:
    """A worker's job: (ko, seed, overrides, keep_shapes) -> the digger's hole and bed; with
    ``keep_shapes`` also the final beads and chain, for the figure."""
    ko, seed, overrides, keep_shapes = job
    res = run_local(load('digger', {'ko': str(ko), 'bed_seed': str(seed), **overrides}))
    row = _keep(res.summary, 'hole_width_m', 'beads_displaced', 'excavated_width_m', 'shape_wave_direction',
                'bed_surface_m', 'error')
    if keep_shapes:
        row['beads'] = res.beads.tolist()
        row['chain'] = np.asarray(res.recording.positions[-1]).tolist()
    return row


def _digger_runs(settings: list[tuple[float, dict]], tick: Callable[[], None],
                 keep_shapes: bool = False) -> list[list[dict]]:
    """The digger for each (ko, scenario overrides as strings) over the DIGGER_SEEDS packings, one
    batch; with ``keep_shapes`` the first packing's final beads and chain are kept for the figure."""
    jobs = [(ko, seed, ov, keep_shapes and seed == DIGGER_SEEDS[0]) for ko, ov in settings for seed in DIGGER_SEEDS]
    runs = _map(_digger_one, jobs, tick)
    n = len(DIGGER_SEEDS)
    return [runs[i * n:(i + 1) * n] for i in range(len(settings))]


def _hole_stats(runs: list[dict]) -> dict:
    w = [r['hole_width_m'] for r in runs]
    return {'hole_width_mean_m': float(np.mean(w)), 'hole_width_sd_m': float(np.std(w))}


def digger(tick: Callable[[], None]) -> dict:
    out = {}
    for ko, runs in zip(DIGGER_KO, _digger_runs([(ko, {}) for ko in DIGGER_KO], tick, keep_shapes=True)):
        out[f'{ko:+.4f}'] = {'ko_nm_per_rad': ko, 'runs': runs, **_hole_stats(runs)}
    return out


def digger_depths(tick: Callable[[], None]) -> dict:
    """Hole width for both signs of ko in shallower beds (DIGGER_DEPTH_BEADS), DIGGER_SEEDS packings each."""
    out = {}
    settings = [(ko, {'bed_beads': str(nb)}) for nb in DIGGER_DEPTH_BEADS for ko in DIGGER_KO[:2]]
    batch = iter(_digger_runs(settings, tick))
    for nb in DIGGER_DEPTH_BEADS:
        by_ko, surface = {}, []
        for ko in DIGGER_KO[:2]:
            runs = next(batch)
            surface += [r['bed_surface_m'] for r in runs]
            by_ko[f'{ko:+.4f}'] = {'ko_nm_per_rad': ko, 'hole_widths_m': [r['hole_width_m'] for r in runs],
                                   **_hole_stats(runs)}
        out[str(nb)] = {'bed_beads': nb, 'bed_surface_m': float(np.mean(surface)), 'by_ko': by_ko}
    return out


def _digger_depth_rows(results: dict) -> list[dict]:
    """Per bed depth, shallowest first (the scenario's bed last): beads, surface [m], and per sign of ko the
    mean and sd of the hole width; plus the difference (+ko) - (-ko) and whether it exceeds twice the spread."""
    dg = results['digger']
    keys = [f'{k:+.4f}' for k in DIGGER_KO[:2]]
    rows = [dict(d) for d in results.get('digger_depths', {}).values()]
    default_surface = float(np.mean([r['bed_surface_m'] for k in keys for r in dg[k]['runs']]))
    rows.append({'bed_beads': None, 'bed_surface_m': default_surface, 'by_ko': {k: dg[k] for k in keys}})
    for r in rows:
        plus, minus = (r['by_ko'][k] for k in keys)
        r['difference_m'] = plus['hole_width_mean_m'] - minus['hole_width_mean_m']
        r['spread_m'] = math.hypot(plus['hole_width_sd_m'], minus['hole_width_sd_m'])
        r['resolved'] = abs(r['difference_m']) > 2 * r['spread_m']
    return sorted(rows, key=lambda r: r['bed_surface_m'])


# ---------------------------------------------------------------------------- figures
def _plots(results: dict, out_dir: Path) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        names.append(name)

    def truss_curves(ax, x, y, style, label):
        # One curve per hinge stiffness, over the snapping points of its ko grid.
        for s in results['truss']:
            g = [p for p in s['grid'] if p['snapping']]
            ax.plot([x(p) for p in g], [y(p) for p in g], style, label=label(s))

    fig, ax = plt.subplots(figsize=(6, 4))
    truss_curves(ax, lambda p: p['ko_nm_per_rad'] * 1e3, lambda p: p['snap_frequency_hz'], 'o-',
                 lambda s: f'B = {s["hinge_stiffness"] * 1e3:g} mN m/rad (ko_c = {s["ko_c_nm_per_rad"] * 1e3:.2f})')
    ax.set_xlabel('non-reciprocity ko [mN m/rad]')
    ax.set_ylabel('snapping frequency [Hz]')
    ax.set_title('truss: snapping frequency vs ko (Fig. 3)', fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'truss_frequency_vs_ko.png')

    fig, ax = plt.subplots(figsize=(6, 4))
    truss_curves(ax, lambda p: p['ko_over_b'], lambda p: p['omega_gamma_over_b'], 'o',
                 lambda s: f'B = {s["hinge_stiffness"] * 1e3:g} mN m/rad')
    s0 = results['truss'][0]
    x = np.linspace(s0['ko_c_over_b'], KO_GRID[-1], 200)
    ax.plot(x, s0['sqrt_law_amplitude'] * np.sqrt(x - s0['ko_c_over_b']), 'k-', lw=1,
            label=f'A (ko/B - {s0["ko_c_over_b"]:.3f})^0.5')
    ax.axvline(CEP_KO_C_OVER_B, color='r', ls='--', lw=1, label='CEP theory 1/(2 sqrt 5) = 0.224')
    ax.set_xlabel('ko / B')
    ax.set_ylabel('omega Gamma / B')
    ax.set_title('truss: collapse of all hinge stiffnesses', fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'truss_collapse.png')

    fig, ax = plt.subplots(figsize=(6, 4))
    pd = results['phase_diagram']
    for snap, style, lab in ((False, dict(marker='s', color='tab:blue'), 'static (polarised)'),
                             (True, dict(marker='o', color='tab:red'), 'self-snapping')):
        pts = [p for p in pd if p['snapping'] == snap]
        ax.scatter([p['ko_over_b'] for p in pts], [p['strain'] for p in pts], label=lab, s=25, **style)
    ax.axvline(CEP_KO_C_OVER_B, color='k', ls='--', lw=1, label='ko_c/B = 0.224 (theory)')
    ax.set_xlabel('ko / B')
    ax.set_ylabel('strain dl / (3 l0)')
    ax.set_title('truss phase diagram (B = 20 mN m/rad)', fontsize=10)
    ax.legend(fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.18), ncol=3)
    save(fig, 'truss_phase_diagram.png')

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, (key, wv) in zip(axes, results['waves'].items()):
        d = np.asarray(wv['dtheta'])
        t = np.asarray(wv['t'])
        lim = float(np.max(np.abs(d))) or 1.0
        im = ax.imshow(d.T, aspect='auto', origin='lower', cmap='RdBu_r', vmin=-lim, vmax=lim,
                       extent=(t[0], t[-1], -0.5, d.shape[1] - 0.5))
        ax.set_xlabel('time t [s]')
        ax.set_title(f'ko = {float(key) * 1e3:+.0f} mN m/rad: direction {wv["summary"]["wave_direction"]:+d}',
                     fontsize=9)
    axes[0].set_ylabel('vertex index')
    fig.colorbar(im, ax=axes, label='dtheta [rad]')
    fig.savefig(out_dir / 'waves_kymograph.png', dpi=110)
    plt.close(fig)
    names.append('waves_kymograph.png')

    cr = [g for g in results['crawler']['grid'] if g['ko_nm_per_rad'] > 0]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    ko = [g['ko_nm_per_rad'] * 1e3 for g in cr]
    ax1.plot(ko, [g['velocity_m_s'] * 1e3 for g in cr], 'o-', label='velocity [mm/s]')
    ax1.plot(ko, [g['frequency_hz'] * 10 for g in cr], 's--', label='snapping frequency x 10 [Hz]')
    ax1.set_ylabel('velocity, frequency')
    ax1.legend(fontsize=8)
    ax1.set_title('crawler: speed, frequency and gait vs ko (Fig. 4c)', fontsize=10)
    ax2.plot(ko, [g['airborne_fraction'] for g in cr], 'o-', color='tab:red')
    ax2.axhline(0.5, color='k', ls=':', lw=1, label='bouncing above (no vertex on the ground)')
    ax2.set_ylabel('airborne fraction')
    ax2.set_xlabel('non-reciprocity ko [mN m/rad]')
    ax2.legend(fontsize=8)
    save(fig, 'crawler_speed_vs_ko.png')

    wk = results['walker']['grid']
    fig, ax = plt.subplots(figsize=(6, 4))
    phi = [r['tilt_rad'] for r in wk]
    for key, style in (('kick+1', 'o'), ('kick-1', 'x')):
        ax.plot(phi, [r[key]['velocity_m_s'] * 1e3 for r in wk], style, label=f'initial {key}')
    ax.plot(phi, [r['velocity_mean_m_s'] * 1e3 for r in wk], 'k-', label='mean of both kicks')
    ax.axhline(0, color='grey', lw=0.5)
    ax.set_xlabel('tilt phi [rad] (phi > 0: the chain leans toward -x)')
    ax.set_ylabel('walking velocity v_x [mm/s]')
    ax.set_title(f'walker: velocity vs tilt (Fig. 4h), ko = {results["walker"]["ko_nm_per_rad"] * 1e3:g} mN m/rad',
                 fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'walker_velocity_vs_tilt.png')

    rg = results['walker'].get('regimes')
    if rg:
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
        for phi, style in zip(WALKER_REGIME_TILT, ('o-', 's--')):
            rows = [r for r in rg['free_rail'] if r['tilt_rad'] == phi]
            ko = [r['ko_nm_per_rad'] * 1e3 for r in rows]
            ax1.plot(ko, [r['com_stroke_m'] * 1e3 for r in rows], style, color='tab:blue',
                     label=f'stroke of the centre of mass, phi = {phi:g}')
            ax1.plot(ko, [abs(r['velocity_m_s']) * 1e3 * 10 for r in rows], style, color='tab:red',
                     label=f'|velocity| x 10 [mm/s], phi = {phi:g}')
        ax1.axvline(rg['paper_ko_nm_per_rad'] * 1e3, color='k', ls=':', label="paper's ko")
        ax1.set_xlabel('non-reciprocity ko [mN m/rad]')
        ax1.set_ylabel('stroke [mm]; |velocity| x 10 [mm/s]')
        ko_m = rg.get('free_rail_moves_from_ko')
        ax1.set_title('walker, free rail: ' + (f'static lean below ko = {ko_m * 1e3:g} mN m/rad' if ko_m
                                               else 'static lean at every ko'), fontsize=10)
        ax1.legend(fontsize=7)
        hr = rg['held_rail']
        phi = [r['tilt_rad'] for r in hr]
        ax2.plot(phi, [r['com_stroke_m'] * 1e3 for r in hr], 'o-', color='tab:blue', label='stroke [mm]')
        ax2.plot(phi, [r['ground_slip_m'] * 1e3 for r in hr], 's-', color='tab:green',
                 label='slip of the foot on the ground [mm]')
        ax2.plot(phi, [r['velocity_m_s'] * 1e3 * 100 for r in hr], '^-', color='tab:red', label='velocity x 100 [mm/s]')
        ax2.axhline(0, color='grey', lw=0.5)
        ax2.set_xlabel('tilt phi [rad]')
        ax2.set_title(f"walker at the paper's ko, rail friction {rg['held_rail_friction_n']:g} N: "
                      f"foot slip <= {rg['held_rail_max_slip_m'] * 1e3:.1f} mm", fontsize=10)
        ax2.legend(fontsize=7)
        save(fig, 'walker_regimes.png')

    wn = results['walker'].get('window')
    if wn:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for r, style in zip(wn['rows'], ('v--', 'o-', '^--', 'x:')):
            phi = [g['tilt_rad'] for g in r['grid']]
            ax.plot(phi, [-g['velocity_mean_m_s'] * 1e3 for g in r['grid']], style,
                    label=f"ko = {r['ko_nm_per_rad'] * 1e3:g} mN m/rad, mu = {r['friction_coefficient']:g}")
        ax.axhline(0, color='grey', lw=0.5)
        ax.set_xlabel('tilt phi [rad]')
        ax.set_ylabel('speed toward the lean [mm/s] (mean of both kicks)')
        ax.set_title('walker: the window with the paper\'s gait (Fig. 4h)', fontsize=10)
        ax.legend(fontsize=8)
        save(fig, 'walker_window.png')

    st = results['walker'].get('stability')
    if st:
        fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(15, 4))
        b = st['base']
        from .stability import draw_leading
        rows = [r for r in b['rows'] if r['converged']]
        marks = [(st['paper_ko_nm_per_rad'], "paper's ko", 'k')]
        if b['onset_ko_nm_per_rad']:
            marks.append((b['onset_ko_nm_per_rad'], f"onset {b['onset_ko_nm_per_rad'] * 1e3:.1f} mN m/rad", 'tab:red'))
        draw_leading(ax1, [r['ko_nm_per_rad'] for r in rows], [r['re_per_s'] for r in rows],
                     [r['im_per_s'] for r in rows], marks, 'leading eigenvalue of the lean')
        ax1.set_title(f"walker's static lean, rigid-arm model, phi = {st['tilt_rad']:g} rad", fontsize=10)
        gs = [g for g in st['gamma'] if g['onset_ko_nm_per_rad']]
        ax2.plot([g['hinge_damping'] * 1e3 for g in gs], [g['onset_ko_nm_per_rad'] * 1e3 for g in gs], 'o-',
                 color='tab:red', label='onset of the instability of the lean')
        ax2.axhline(st['paper_ko_nm_per_rad'] * 1e3, color='k', ls=':', label="paper's ko")
        ax2.axvline(b['hinge_damping'] * 1e3, color='tab:green', ls=':', label='Agilus 3 mm (calibrated)')
        ax2.set_xlabel('hinge damping Gamma [mN m s/rad]')
        ax2.set_ylabel('ko at the onset [mN m/rad]')
        ax2.set_title('below the curve the lean is linearly stable', fontsize=10)
        ax2.legend(fontsize=7)
        ts = [t for t in st.get('tilts', []) if t['onset_ko_nm_per_rad']]
        ax3.plot([t['tilt_rad'] for t in ts], [t['onset_ko_nm_per_rad'] * 1e3 for t in ts], 'o-', color='tab:red',
                 label='onset of the instability of the lean')
        for k in st.get('window_ko_nm_per_rad', []):
            ax3.axhline(k * 1e3, color='tab:purple', ls=':', lw=0.8, label=f'window runs: ko = {k * 1e3:g} mN m/rad')
        ax3.set_xlabel('tilt phi [rad]')
        ax3.set_ylabel('ko at the onset [mN m/rad]')
        ax3.set_title(f"the tilt lowers the onset (mu = {ts[0]['friction_coefficient']:g})" if ts else '', fontsize=10)
        ax3.legend(fontsize=7)
        save(fig, 'walker_lean_stability.png')

    kc = results['kicks']
    fig, ax = plt.subplots(figsize=(8, 3.5))
    t = np.asarray(kc['t'])
    d = np.asarray(kc['dtheta'])
    for j in range(d.shape[1]):
        ax.plot(t, d[:, j], lw=0.8, label=f'dtheta_{j + 1}')
    for k in kc['summary']['kick_recovery']:
        ax.axvline(k['t_kick_s'], color='k', ls='--', lw=1)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('hinge angle dtheta [rad]')
    ax.set_title('crawler kicked three times (dashed): the limit cycle returns', fontsize=10)
    ax.legend(fontsize=7, ncol=4)
    save(fig, 'kick_recovery.png')

    fo = sorted(results['follower']['grid'], key=lambda r: r['follower_force_n'])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([r['follower_force_n'] for r in fo], [r['theta_s_peak_to_peak_rad'] for r in fo], 'o-',
            label='theta_S peak to peak (oscillation)')
    ax.plot([r['follower_force_n'] for r in fo], [r['theta_s_mean_rad'] for r in fo], 's--', label='theta_S mean')
    ax.set_xscale('symlog', linthresh=0.1)
    ax.set_xlabel('follower force F^a [N]')
    ax.set_ylabel('theta_S [rad]')
    ax.set_title('pinned truss with follower forces (SI Sec. 5)', fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'follower.png')

    dg = results['digger']
    fig, axes = plt.subplots(1, len(dg) + 1, figsize=(4 * (len(dg) + 1), 3.6))
    for ax, (key, d) in zip(axes, dg.items()):
        r0 = d['runs'][0]
        b = np.asarray(r0['beads'])
        ax.scatter(b[:, 0] * 100, b[:, 1] * 100, s=4, color='grey')
        c = np.asarray(r0['chain'])
        ax.plot(c[:, 0] * 100, c[:, 1] * 100, 'o-', color='tab:red', ms=3)
        ax.set_xlim(-16, 16)
        ax.set_ylim(-1, 20)
        ax.set_aspect('equal')
        ax.set_xlabel('x [cm]')
        ax.set_title(f'ko = {d["ko_nm_per_rad"] * 1e3:+.1f} mN m/rad: hole {r0["hole_width_m"] * 100:.1f} cm',
                     fontsize=9)
    axes[0].set_ylabel('y [cm]')
    ax = axes[-1]
    keys = list(dg)
    ax.bar(range(len(keys)), [dg[k]['hole_width_mean_m'] * 1e3 for k in keys],
           yerr=[dg[k]['hole_width_sd_m'] * 1e3 for k in keys], color='tab:blue', capsize=4)
    ax.set_xticks(range(len(keys)), [f'{dg[k]["ko_nm_per_rad"] * 1e3:+.1f}' for k in keys])
    ax.set_xlabel('ko [mN m/rad]')
    ax.set_ylabel(f'hole width [mm], mean +- sd of {len(DIGGER_SEEDS)}')
    save(fig, 'digger_holes.png')

    if results.get('digger_depths'):
        rows = _digger_depth_rows(results)
        fig, ax = plt.subplots(figsize=(5.2, 3.6))
        for i, (k, color) in enumerate(zip([f'{k:+.4f}' for k in DIGGER_KO[:2]], ('tab:red', 'tab:blue'))):
            ax.errorbar([r['bed_surface_m'] * 100 + (i - 0.5) * 0.1 for r in rows],
                        [r['by_ko'][k]['hole_width_mean_m'] * 1e3 for r in rows],
                        yerr=[r['by_ko'][k]['hole_width_sd_m'] * 1e3 for r in rows], fmt='o-', color=color,
                        capsize=3, label=f'ko = {float(k) * 1e3:+.1f} mN m/rad')
        ax.axvline(rows[-1]['bed_surface_m'] * 100, color='grey', lw=0.8, ls=':')
        ax.text(rows[-1]['bed_surface_m'] * 100, ax.get_ylim()[1], ' scenario', va='top', fontsize=8, color='grey')
        ax.set_xlabel('settled bed depth [cm]')
        ax.set_ylabel(f'hole width [mm], mean +- sd of {len(DIGGER_SEEDS)}')
        ax.set_title('digger: hole width vs bed depth (ko > 0: waves start in the bed)\n'
                     'paper: wider when the waves start in the pile (no widths or depth given)', fontsize=9)
        ax.legend(fontsize=8)
        save(fig, 'digger_depth.png')
    return names


def _rel(ours: float, paper: float) -> str:
    return f'{(ours - paper) / paper * 100:+.1f} %' if paper else 'n/a'


def write_markdown(results: dict, out_dir: Path) -> Path:
    L = ['# oddchain: the paper\'s experiments, rerun', '',
         f'Code revision `{results["revision"]}`; runs took {results["wall_s"]:.0f} s '
         f'({results["runs"]} runs, `--transport local`). Regenerate with `./oddchain report {out_dir}`.', '',
         '## Truss (Fig. 3): self-snapping through the critical exceptional point', '',
         '| hinge B [mN m/rad] | quantity | paper | ours | relative difference |', '|---|---|---|---|---|']
    for s in results['truss']:
        b = s['hinge_stiffness'] * 1e3
        L.append(f'| {b:g} | onset ko_c / B | {CEP_KO_C_OVER_B:.4f} (theory) | {s["ko_c_over_b"]:.4f} | '
                 f'{_rel(s["ko_c_over_b"], CEP_KO_C_OVER_B)} |')
        L.append(f'| {b:g} | exponent of omega ~ (ko - ko_c)^beta | {PAPER_EXPONENT} | {s["exponent"]:.3f} | '
                 f'{_rel(s["exponent"], PAPER_EXPONENT)} |')
    L += ['', 'Onset by bisection on "snapping" to a width of 0.001 in ko/B, 30 s runs; exponent fitted to '
          f'omega Gamma/B at ko/B - ko_c/B = {", ".join(map(str, EXPONENT_DELTAS))}. Motor torques are held '
          'for each 10 ms tick (zero-order hold), which the paper\'s continuous theory does not have.', '',
          '![frequency](truss_frequency_vs_ko.png)', '', '![collapse](truss_collapse.png)', '',
          '![phase diagram](truss_phase_diagram.png)', '']
    bc = results['buckled_chain']
    a = bc['analysis']
    L += ['## Buckled 12-vertex chain (Fig. 1)', '',
          '| quantity | paper | ours |', '|---|---|---|',
          f'| persistent snapping | yes | {"yes" if a.get("snapping") else "no"} |',
          f'| dominant frequency of the centre of mass [Hz] | not stated | {a.get("dominant_frequency_hz", 0):.3f} |',
          f'| a_1, a_2 rms (dominant modes) | a_1, a_2 dominate | '
          f'{", ".join(f"{x:.3g}" for x in a.get("mode_rms", []))} |',
          f'| phase of a_2 relative to a_1 | out of phase | {bc["a1_a2_phase_deg"]:+.0f} deg |', '',
          f'Analysed from its MCAP recording (`{bc["recording"]}`) like a lab recording; figures in '
          '`buckled-chain/`: ' + ', '.join(f'[{f}](buckled-chain/{f})' for f in bc['figures']), '',
          '![torques](buckled-chain/kymograph_torques.png)', '']
    L += ['## One-way waves in the 22-vertex chain (Fig. 2)', '',
          '| ko [mN m/rad] | wave direction | travel [vertices] | asymmetry (R - L)/(R + L) |', '|---|---|---|---|']
    for key, wv in results['waves'].items():
        s = wv['summary']
        L.append(f'| {float(key) * 1e3:+.0f} | {s["wave_direction"]:+d} | {s["wave_travel_vertices"]:+.2f} | '
                 f'{s["wave_asymmetry"]:+.2f} |')
    L += ['', 'Paper: the bending travels one way and the way is set by the sign of ko. Kick: middle vertex '
          '(11), 5 mm at t = 0.', '', '![waves](waves_kymograph.png)', '']
    L += _locomotion_markdown(results)
    L += _digger_markdown(results)
    path = out_dir / 'report.md'
    path.write_text('\n'.join(L))
    return path


def _digger_markdown(results: dict) -> list[str]:
    dg = results['digger']
    L = ['## Digger (Fig. 4f)', '', '| ko [mN m/rad] | hole width [mm] (mean +- sd) | beads displaced (mean) | '
         'shape wave direction (seed 0) |', '|---|---|---|---|']
    for d in dg.values():
        L.append(f'| {d["ko_nm_per_rad"] * 1e3:+.1f} | {d["hole_width_mean_m"] * 1e3:.1f} +- '
                 f'{d["hole_width_sd_m"] * 1e3:.1f} | {np.mean([r["beads_displaced"] for r in d["runs"]]):.0f} | '
                 f'{d["runs"][0].get("shape_wave_direction", 0):+d} |')
    plus, minus = dg[f'{DIGGER_KO[0]:+.4f}'], dg[f'{DIGGER_KO[1]:+.4f}']
    diff = plus['hole_width_mean_m'] - minus['hole_width_mean_m']
    spread = math.hypot(plus['hole_width_sd_m'], minus['hole_width_sd_m'])
    L += ['', 'Paper: the sign of ko matters because the clamp gives the chain a polarity; waves that run into the '
          'pile burrow and leave a narrower hole, waves that start in the pile sweep and leave a wider one (no '
          'widths in the text). In the free chain (`wave`) ko > 0 sends waves toward vertex 0, here the clamp, '
          f'i.e. out of the pile. Ours: hole width difference (+ko) - (-ko) = {diff * 1e3:+.1f} mm against a '
          f'seed-to-seed spread of {spread * 1e3:.1f} mm: '
          f'{"resolved" if abs(diff) > 2 * spread else "not resolved (within the scatter)"}; both active diggers '
          'dig wider holes than the passive chain pushed in the same way. Our bed has no tangential friction.', '',
          '![digger](digger_holes.png)', '']
    if results.get('digger_depths'):
        rows = _digger_depth_rows(results)
        wider = [r for r in rows if r['resolved'] and r['difference_m'] > 0]
        L += ['### Hole width vs bed depth', '',
              f'The same protocol in shallower beds (fewer beads in the same box), {len(DIGGER_SEEDS)} packings each.', '',
              '| beads | bed depth [cm] | hole, ko > 0 [mm] | hole, ko < 0 [mm] | (+ko) - (-ko) [mm] | > 2x spread |',
              '|---|---|---|---|---|---|']
        for r in rows:
            p, m = (r['by_ko'][f'{k:+.4f}'] for k in DIGGER_KO[:2])
            L.append(f'| {r["bed_beads"] or "scenario"} | {r["bed_surface_m"] * 100:.1f} | '
                     f'{p["hole_width_mean_m"] * 1e3:.1f} +- {p["hole_width_sd_m"] * 1e3:.1f} | '
                     f'{m["hole_width_mean_m"] * 1e3:.1f} +- {m["hole_width_sd_m"] * 1e3:.1f} | '
                     f'{r["difference_m"] * 1e3:+.1f} | {"yes" if r["resolved"] else "no"} |')
        L += ['', f'ko > 0 (waves that start in the bed) digs the wider hole, the paper\'s sense, by more than twice '
              f'the spread in {len(wider)} of the {len(rows)} beds'
              + (' (' + ', '.join(f'{r["bed_surface_m"] * 100:.1f}' for r in wider) + ' cm deep)' if wider else '')
              + '. The difference (+ko) - (-ko) by depth, shallowest first: '
              + ', '.join(f'{r["difference_m"] * 1e3:+.1f}' for r in rows)
              + ' mm. The paper does not give its bed\'s depth.', '', '![digger depth](digger_depth.png)', '']
    return L


def _percent(summary: dict) -> str:
    """A run's saturated_fraction in percent ('n/a' in results written before it was measured)."""
    f = summary.get('saturated_fraction')
    return 'n/a' if f is None else f'{100 * f:.0f}'


def _walker_regimes_markdown(rg: dict, stick_velocity: float) -> list[str]:
    run = rg['run']
    L = ['### Why the walker differs from the paper', '',
         f"Runs of {run['duration']} s with stick velocity {stick_velocity:g} m/s (creep of the "
         'regularised friction cannot pass for walking). Stroke: 5th-95th percentile of the centre of mass '
         'about its trend; slip: distance the vertices on the ground slid; saturated: share of motor-ticks at '
         'tau_max (the paper runs its walker saturated during the stroke).', '',
         '| rail | ko [mN m/rad] | phi [rad] | velocity [mm/s] | stroke [mm] | ground slip [mm] | saturated [%] |',
         '|---|---|---|---|---|---|---|']
    for r in rg['free_rail']:
        L.append(f"| free | {r['ko_nm_per_rad'] * 1e3:g} | {r['tilt_rad']:g} | {r['velocity_m_s'] * 1e3:+.2f} | "
                 f"{r['com_stroke_m'] * 1e3:.1f} | {r['ground_slip_m'] * 1e3:.1f} | {_percent(r)} |")
    for r in rg['held_rail']:
        L.append(f"| friction {rg['held_rail_friction_n']:g} N | {rg['paper_ko_nm_per_rad'] * 1e3:g} | "
                 f"{r['tilt_rad']:g} | {r['velocity_m_s'] * 1e3:+.2f} | {r['com_stroke_m'] * 1e3:.1f} | "
                 f"{r['ground_slip_m'] * 1e3:.1f} | {_percent(r)} |")
    ko_m = rg.get('free_rail_moves_from_ko')
    held0 = next((r for r in rg['held_rail'] if r['tilt_rad'] == 0), None)
    L += ['', f"Free rail: the centre of mass moves (stroke > {WALKER_MOVES_STROKE * 1e3:g} mm at phi = 0) from ko = "
          + (f"{ko_m * 1e3:g} mN m/rad" if ko_m else 'none of these ko')
          + f" on; the paper's ko is {rg['paper_ko_nm_per_rad'] * 1e3:g}. Where it walks, it walks at phi = 0 too "
          '(a symmetry-broken cycle). Rail friction '
          f"{rg['held_rail_friction_n']:g} N at the paper's ko: stroke at phi = 0 "
          + (f"{held0['com_stroke_m'] * 1e3:.0f} mm" if held0 else 'n/a')
          + f", foot slip <= {rg['held_rail_max_slip_m'] * 1e3:.1f} mm at every phi: a chain stepping back and forth in "
          'place (the paper\'s "step forward, equal step back") with nothing to walk with. See the README, Known '
          'gaps.', '', '![walker regimes](walker_regimes.png)', '']
    return L


def _walker_window_markdown(wn: dict, stick_velocity: float) -> list[str]:
    phis = [g['tilt_rad'] for g in wn['rows'][0]['grid']]
    L = ['### The window where our walker has the paper\'s gait', '',
         f"Both kicks, {wn['run']['duration']} s, stick velocity {stick_velocity:g} m/s; speed toward "
         'the lean (mean of the kicks) [mm/s]. ko and mu are our choices, found in a map (README, Known gaps), '
         'not the paper\'s values.', '',
         '| ko [mN m/rad] | mu | ' + ' | '.join(f'phi = {p:g}' for p in phis) + ' | largest |v| at phi = 0 | '
         'grows with phi up to [rad] | saturated [%] at each phi |',
         '|---|---|' + '---|' * len(phis) + '---|---|---|']
    for r in wn['rows']:
        sat = ' '.join(_percent(g['kick+1']) for g in r['grid'])
        up_to = r['increasing_up_to_rad']          # 0: the speed does not grow from phi = 0 on
        L.append(f"| {r['ko_nm_per_rad'] * 1e3:g} | {r['friction_coefficient']:g} | "
                 + ' | '.join(f"{-g['velocity_mean_m_s'] * 1e3:+.2f}" for g in r['grid'])
                 + f" | {r['at_zero_tilt_m_s'] * 1e3:.2f} | {f'{up_to:g}' if up_to > 0 else 'no'} | {sat} |")
    L += ['', 'Paper: no net motion at phi = 0, a walking speed toward the tilt that grows with phi, at '
          'ko = 8.46 mN m/rad. Ours: that gait appears only just above the onset of the stepping cycle '
          '(ko ~ 19 mN m/rad, 2.2x the paper\'s) and with a slippery foot (mu <= 0.2; a silicone foot would '
          'grip harder); a little above, the cycle walks at phi = 0 too; with mu = 1 the foot does not slip. '
          'The window\'s motors reach tau_max seldom if at all (saturated: share of motor-ticks at tau_max, '
          'kick +, phi = 0 to the right), where the paper\'s walker strokes with saturated motors. '
          'See the README, Known gaps.', '',
          '![walker window](walker_window.png)', '']
    return L


def _walker_signs_markdown(sg: dict, waves: dict) -> list[str]:
    """Which sign of ko walks. The walker's vertex 0 is its clamped top, so a wave that amplifies toward
    vertex 0 (the wave scenario's wave_direction -1) leads from the foot."""
    toward = waves.get(f'{WAVE_KO:+.3f}', {}).get('summary', {}).get('wave_direction', 0)
    foot_led = -toward                  # the sign of ko whose waves run toward the clamp (0: not known)

    def lead(ko: float) -> str:
        return '?' if not foot_led else 'foot-led' if np.sign(ko) == foot_led else 'clamp-led'
    phis = [g['tilt_rad'] for g in sg['rows'][0]['grid']]
    L = ['### Which sign of ko walks', '',
         'Both kicks; v_x [mm/s] for kick + / kick -, and the centre-of-mass stroke [mm] (kick +). Waves amplify '
         f'toward the clamp (lead from the foot) for ko {"> 0" if foot_led > 0 else "< 0" if foot_led else "?"} '
         '(the one-way waves above: the walker\'s vertex 0 is its clamped top).', '',
         '| ko [mN m/rad] | mu | run [s] | waves lead | ' + ' | '.join(f'phi = {p:g}' for p in phis)
         + ' | moves (stroke > %g mm) |' % (sg['moves_stroke_m'] * 1e3), '|---|---|---|---|' + '---|' * len(phis) + '---|']
    for r in sg['rows']:
        cells = [f"{g['kick+1']['velocity_m_s'] * 1e3:+.2f} / {g['kick-1']['velocity_m_s'] * 1e3:+.2f} "
                 f"({g['kick+1']['com_stroke_m'] * 1e3:.1f})" for g in r['grid']]
        L.append(f"| {r['ko_nm_per_rad'] * 1e3:+g} | {r['friction_coefficient']:g} | {r['duration_s']:g} | "
                 f"{lead(r['ko_nm_per_rad'])} | " + ' | '.join(cells) + f" | {'yes' if r['moves'] else 'no'} |")
    found = [] if foot_led else ["the waves' direction is not known (no wave runs in the results)"]
    for a in ([] if not foot_led else sorted({abs(r['ko_nm_per_rad']) for r in sg['rows']})):
        moving = sorted(lead(r['ko_nm_per_rad']) for r in sg['rows'] if abs(r['ko_nm_per_rad']) == a and r['moves'])
        found.append(f'at |ko| = {a * 1e3:g} mN m/rad ' + ('neither sign moves' if not moving else 'both signs move'
                     if len(moving) == 2 else f'only the {moving[0]} sign moves'))
    L += ['', 'Paper: only waves leading from the foot give a persistent walking gait. Ours: ' + '; '.join(found)
          + '. See the README, Known gaps.', '']
    return L


def _walker_stability_markdown(st: dict) -> list[str]:
    b, paper = st['base'], st['paper_ko_nm_per_rad']

    def ko(x):
        return f'{x * 1e3:.1f}' if x else 'none up to 40'
    L = ['### Why the lean: its linear stability in a second model', '',
         'A second implementation of the same physics (`sim_bridge/physics/standing.py`: rigid arms in reduced '
         'coordinates, continuous torques, equilibria by a root solve, stability from the eigenvalues; tests '
         'check it against the engine), started from the engine\'s lean at the paper\'s ko and followed in ko. '
         f"phi = {st['tilt_rad']:g} rad.", '',
         f"The lean is stable up to ko = {ko(b['onset_ko_nm_per_rad'])} mN m/rad "
         + (f"({b['onset_ko_nm_per_rad'] / paper:.1f}x the paper's {paper * 1e3:g}, at which the paper's chain steps), "
            f"where it loses its stability to an oscillation of {b['onset_omega_per_s'] / (2 * math.pi):.2f} Hz (a Hopf "
            'bifurcation). ' if b['onset_ko_nm_per_rad'] else '. ')
         + (f"At the paper's ko its slowest mode {'decays' if b['leading_at_paper_ko_per_s'] < 0 else 'grows'} at "
            f"{abs(b['leading_at_paper_ko_per_s']):.2f} /s. " if b['leading_at_paper_ko_per_s'] is not None else ''), '',
         '| changed from the scenario | onset ko [mN m/rad] |', '|---|---|',
         f"| nothing (Gamma = {b['hinge_damping'] * 1e3:g} mN m s/rad) | {ko(b['onset_ko_nm_per_rad'])} |"]
    for v in st['variants']:
        val = str(v['value']).lower() if isinstance(v['value'], bool) else f"{v['value']:g}"
        L.append(f"| {v['parameter']} = {val} | {ko(v['onset_ko_nm_per_rad'])} |")
    for g in st['gamma']:
        L.append(f"| hinge_damping = {g['hinge_damping'] * 1e3:g} mN m s/rad | {ko(g['onset_ko_nm_per_rad'])} |")
    ts = [t for t in st.get('tilts', []) if t['onset_ko_nm_per_rad']]
    if ts:
        f = [t['onset_omega_per_s'] / (2 * math.pi) for t in ts]
        L += ['', f"The onset against the tilt, at the window's foot friction mu = {ts[0]['friction_coefficient']:g}: "
              + ', '.join(f"{t['onset_ko_nm_per_rad'] * 1e3:.2f} at phi = {t['tilt_rad']:g}" for t in ts)
              + ' mN m/rad, at ' + (f'{min(f):.2f}' if f'{min(f):.2f}' == f'{max(f):.2f}' else f'{min(f):.2f}-{max(f):.2f}')
              + ' Hz. A ko between the onset at phi = 0 and the lower ones '
              'at phi > 0 leaves the lean stable at phi = 0 (no motion) and unstable at phi > 0, the further above '
              'its onset the larger phi. '
              + ('For the window\'s runs (walker_window.png): '
                 + '; '.join(f"ko = {k * 1e3:g} mN m/rad is above the onset at phi = "
                             + (', '.join(f"{t['tilt_rad']:g}" for t in ts if k > t['onset_ko_nm_per_rad']) or 'none')
                             for k in st['window_ko_nm_per_rad']) if st.get('window_ko_nm_per_rad') else '')
              + ' (this model\'s torques are continuous; the engine holds them for 10 ms, like a ~5 ms delay, and a '
              '50 ms delay lowered the engine\'s onset by ~1 mN m/rad: README, Known gaps).']
    gp = st.get('gamma_for_paper_onset')
    low = [v for v in st['variants'] if v['onset_ko_nm_per_rad'] and v['onset_ko_nm_per_rad'] <= paper]
    L += ['', ('Of the other changes, ' + ', '.join(f"{v['parameter']} = {v['value']}" for v in low)
               + ' bring(s) the onset down to the paper\'s ko. ' if low else
               'None of the other changes brings the onset down to the paper\'s ko. ')
          + (f"The hinge damping does at Gamma ~ {gp * 1e3:.1f} mN m s/rad, {gp / b['hinge_damping']:.2f}x the "
             'calibrated Agilus 3 mm value. ' if gp else 'Nor does a hinge damping on this grid. ')
          + 'The onset is the first crossing of zero; the leading mode changes where a vertex touches or leaves the '
          'ground, so the growth rate is not monotonic in ko. With the damping lowered that far the engine\'s chain '
          'does not take up the paper\'s gait either (README, Known gaps).', '',
          '![walker lean stability](walker_lean_stability.png)', '']
    return L


def _locomotion_markdown(results: dict) -> list[str]:
    cr = results['crawler']['grid']
    L = ['## Crawler (Fig. 4a-d)', '',
         '| ko [mN m/rad] | velocity [mm/s] | [body lengths/s] | frequency [Hz] | airborne fraction | gait | '
         'shape wave direction |', '|---|---|---|---|---|---|---|']
    for g in cr:
        L.append(f'| {g["ko_nm_per_rad"] * 1e3:+g} | {g["velocity_m_s"] * 1e3:+.2f} | {g["velocity_bl_s"]:+.4f} | '
                 f'{g.get("frequency_hz", 0):.2f} | {g["airborne_fraction"]:.2f} | {g["gait"]} | '
                 f'{g.get("shape_wave_direction", 0):+d} |')
    pos = [g for g in cr if g['ko_nm_per_rad'] > 0]
    switch = next((g['ko_nm_per_rad'] for g in pos if g['gait'] == 'bouncing'), None)
    aligned = all(np.sign(g['velocity_m_s']) == g.get('shape_wave_direction') for g in cr
                  if abs(g['velocity_m_s']) > 1e-4)
    L += ['', 'Paper: speed grows with ko, then the gait switches from crawling to bouncing (both limbs off the '
          'substrate) as the snapping frequency approaches the time scale of the vertical motion; the crawler '
          'moves the way its shape wave runs (rear to head). The paper gives no numbers in the text for Fig. 4c. '
          f'Ours: gait switch at ko = {switch * 1e3 if switch else float("nan"):g} mN m/rad; direction of motion = '
          f'direction of the shape wave in every moving run: {"yes" if aligned else "NO"}. Gait threshold: no '
          'vertex on the ground more than half of the time.', '', '![crawler](crawler_speed_vs_ko.png)', '']
    wk = results['walker']
    L += ['## Walker (Fig. 4g-h)', '', '| tilt phi [rad] | v_x, kick + [mm/s] | v_x, kick - [mm/s] | mean [mm/s] |',
          '|---|---|---|---|']
    for r in wk['grid']:
        L.append(f'| {r["tilt_rad"]:+.2f} | {r["kick+1"]["velocity_m_s"] * 1e3:+.2f} | '
                 f'{r["kick-1"]["velocity_m_s"] * 1e3:+.2f} | {r["velocity_mean_m_s"] * 1e3:+.2f} |')
    L += ['', f'Paper: no net motion at phi = 0; walking toward the tilt with a velocity that grows with phi. '
          f'Ours (ko = {wk["ko_nm_per_rad"] * 1e3:g} mN m/rad): walking speed toward the lean increasing with '
          f'phi >= 0: **{"yes" if wk["increasing_with_phi"] else "no"}**. At phi = 0 a single run walks in the '
          'direction its initial kick breaks the mirror symmetry (the two kicks give mirror images, mean 0); '
          'see the README for what differs from the paper.', '', '![walker](walker_velocity_vs_tilt.png)', '']
    vs = wk.get('stick_velocity_m_s', 1e-4)
    if wk.get('regimes'):
        L += _walker_regimes_markdown(wk['regimes'], vs)
    if wk.get('window'):
        L += _walker_window_markdown(wk['window'], vs)
    if wk.get('signs'):
        L += _walker_signs_markdown(wk['signs'], results.get('waves', {}))
    if wk.get('stability'):
        L += _walker_stability_markdown(wk['stability'])
    kc = results['kicks']['summary']
    L += ['## Recovery after kicks (Fig. S-Robustness)', '',
          '| kick at [s] | largest hinge jump [rad] | amplitude before [rad] | amplitude after recovery [rad] | '
          'ratio | within 5 % |', '|---|---|---|---|---|---|']
    for k in kc['kick_recovery']:
        L.append(f'| {k["t_kick_s"]:g} | {k["kick_dtheta_jump_rad"]:.2f} | {k["amplitude_before_rad"]:.4f} | '
                 f'{k["amplitude_after_rad"]:.4f} | {k["ratio"]:.4f} | {"yes" if k["recovered"] else "no"} |')
    L += ['', 'Paper: the crawler returns to the same limit cycle after each manual perturbation. Amplitude: '
          f'standard deviation of the hinge angles over {kc["recovery_window_s"]:g} s, before the kick and at the '
          'end of its recovery.', '', '![kicks](kick_recovery.png)', '']
    return L + _follower_markdown(results['follower'])


def _follower_markdown(res: dict) -> list[str]:
    fo = res['grid']
    n_snap = sum(1 for r in fo if r.get('snapping'))
    L = ['## Follower forces (SI Sec. 5)', '',
          f'Paper: the pinned truss driven by follower forces has a critical exceptional point like the odd '
          f'truss. Ours: {n_snap} of {len(fo)} follower forces from -10 to 10 N gave oscillations '
          '(theta_S peak to peak below).', '']
    rigid = [r for r in fo if r.get('rigid_rest_points') is not None]
    if rigid:                     # (a results.json from before the rigid-arm analysis has no such rows)
        every = all(r['rigid_stable'] > 0 for r in rigid)
        gaps = [r['rest_gap_l0'] for r in rigid if r.get('rest_gap_l0') is not None]

        def span(key):
            lo, hi = min(r[key] for r in rigid), max(r[key] for r in rigid)
            return f'{lo}' if lo == hi else f'{lo}-{hi}'
        k = res.get('arm_stiffness_k_l0sq_over_b')
        L += [f'Why: with rigid arms the pinned truss is a four-bar linkage, one degree of freedom on a closed loop '
              f'of shapes (`sim_bridge/physics/fourbar.py`). The follower forces do work round the loop '
              f'({res["rigid_work_per_turn_l0"]:+.3f} F l0 per turn), but their generalised force changes sign on it '
              f'({res.get("rigid_force_sign_changes")} times). '
              + (f'At every force of the grid the loop has rest points ({span("rigid_rest_points")}, '
                 f'{span("rigid_stable")} of them stable), and an overdamped motion with one degree of freedom stops '
                 'at one: with rigid arms the truss cannot oscillate.' if every else
                 'At some forces of the grid the loop has no stable rest point, where a rigid truss would go round it.')
              + (f' The engine\'s truss (arms k l0^2/B = {k:.0f})' if k else ' The engine\'s truss')
              + (f' rests {min(gaps):.3f}-{max(gaps):.3f} l0 from the nearest stable one (the most at the largest |F|, '
                 'where its arms stretch or shorten by up to ~2F/k; with stiffer arms the gap falls as 1/k).' if gaps
                 else ' has no rest shape to compare.')
              , '']
    flat = [r for r in fo if r.get('flat_max_imag_per_s') is not None]
    if flat:
        real = all(r['flat_max_imag_per_s'] == 0 for r in flat)
        one_sign = all(r['flat_coupling_product'] >= 0 for r in flat)
        L += ['The flat state (the linearisation the SI classifies; `fourbar.flat_jacobian`, checked against the '
              'engine in `tests/test_fourbar.py`): at every force of the grid the couplings of its symmetric and '
              f'antisymmetric modes have {"one sign" if one_sign else "opposite signs at some forces"} '
              f'(J_SA J_AS >= 0{"" if one_sign else " not everywhere"}) and its eigenvalues are '
              f'{"real" if real else "complex at some forces"}. '
              + ('A critical exceptional point needs couplings of opposite signs, as the odd torques give the odd '
                 'truss, so the follower truss of the SI\'s own model has none; see the README for the SI\'s '
                 'Jacobian.' if real and one_sign else ''), '']
    L += ['| F^a [N] | oscillating | theta_S peak to peak [rad] | theta_S mean [rad] | rigid-arm rest points '
          '(stable) | engine vs nearest stable [l0] |', '|---|---|---|---|---|---|']
    for r in sorted(fo, key=lambda r: r['follower_force_n']):
        rest = f'{r["rigid_rest_points"]} ({r["rigid_stable"]})' if r.get('rigid_rest_points') is not None else '-'
        gap = f'{r["rest_gap_l0"]:.4f}' if r.get('rest_gap_l0') is not None else '-'
        L.append(f'| {r["follower_force_n"]:+g} | {"yes" if r.get("snapping") else "no"} | '
                 f'{r["theta_s_peak_to_peak_rad"]:.3g} | {r["theta_s_mean_rad"]:+.3f} | {rest} | {gap} |')
    L += ['', '![follower](follower.png)', '']
    return L


#: The report's experiments in the order they run: (key in results.json, what the progress line says, run).
SECTIONS: tuple[tuple[str, str, Callable], ...] = (
    ('truss', 'truss: onset, frequencies, exponent for B = 20, 8.5, 6.8 mN m/rad',
     lambda tick, out: [truss_series(m, b, ko_c, tick)
                        for (m, b), ko_c in zip(TRUSS_MATERIALS, truss_onsets(TRUSS_MATERIALS, tick))]),
    ('phase_diagram', 'truss phase diagram (ko, strain)', lambda tick, out: phase_diagram(tick)),
    ('buckled_chain', 'buckled chain (recorded, analysed from MCAP)', lambda tick, out: buckled_chain(out, tick)),
    ('waves', 'waves, both signs of ko', lambda tick, out: waves(tick)),
    ('crawler', 'crawler: speed and gait vs ko', lambda tick, out: crawler(tick)),
    ('walker', 'walker: velocity vs tilt, regimes, window, stability of the lean', lambda tick, out: walker(tick)),
    ('kicks', 'crawler kicked three times', lambda tick, out: kicks(tick)),
    ('follower', 'follower forces', lambda tick, out: follower(tick)),
    ('digger', 'digger: hole width, both signs of ko and passive', lambda tick, out: digger(tick)),
    ('digger_depths', 'digger in shallower beds', lambda tick, out: digger_depths(tick)),
)
#: The experiments finished so far (OUT_DIR/partial.json): an interrupted report started again at the
#: same clean revision goes on from there; results.json replaces it at the end.
PARTIAL_FILE = 'partial.json'


def _run_sections(out_dir: Path, rev: str, jobs: int) -> dict:
    """Run every section of SECTIONS not already finished in OUT_DIR/partial.json (kept only for the same
    revision without local changes: otherwise the code may have changed), saving each as it ends."""
    partial_path = out_dir / PARTIAL_FILE
    done: dict = {}
    old: dict = {}
    if partial_path.is_file():
        try:
            old = json.loads(partial_path.read_text())
        except ValueError:
            old = {}
        clean = not rev.endswith('+dirty') and rev != 'unknown'
        if clean and old.get('revision') == rev:
            done = old.get('sections', {})
            print(f'oddchain report: going on from {partial_path}: {", ".join(done)} already done', file=sys.stderr)
        else:
            why = ('this checkout has local changes' if not clean
                   else f'it is from revision {old.get("revision")}, this is {rev}')
            print(f'oddchain report: not going on from {partial_path} ({why}): running everything', file=sys.stderr)
    t0 = time.monotonic()
    runs = [0]
    n_before = int(old.get('runs', 0)) if done else 0

    counting = [False]                      # a count line is open (rewritten in place by \r)

    def tick():
        runs[0] += 1
        if runs[0] % 10 == 0:
            print(f'\r  {runs[0]} runs, {time.monotonic() - t0:.0f} s', end='', file=sys.stderr, flush=True)
            counting[0] = True
    with worker_pool(jobs):
        for k, (key, label, run) in enumerate(SECTIONS):
            if key in done:
                continue
            end_count = '\n' if counting[0] else ''
            print(f'{end_count}[{k + 1}/{len(SECTIONS)}] {label}', file=sys.stderr, flush=True)
            counting[0] = False
            done[key] = run(tick, out_dir)
            tmp = partial_path.with_suffix('.tmp')
            tmp.write_text(json.dumps({'revision': rev, 'sections': done, 'runs': n_before + runs[0]}))
            tmp.replace(partial_path)                 # atomic: a kill leaves the old file or the new one
    print('', file=sys.stderr)
    return {'revision': rev, **done, 'runs': n_before + runs[0], 'wall_s': time.monotonic() - t0, 'jobs': jobs}


def main_args(args) -> int:
    from .dds_run import git_revision
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = out_dir / 'results.json'
    rev = git_revision()
    results = None
    if args.reuse and cache.is_file():
        results = json.loads(cache.read_text())
        print(f'oddchain report: reusing {cache} (revision {results.get("revision")})', file=sys.stderr)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if results is None:
        results = _run_sections(out_dir, rev, jobs)
        cache.write_text(json.dumps(results))
        (out_dir / PARTIAL_FILE).unlink(missing_ok=True)
    figs = _plots(results, out_dir)
    md = write_markdown(results, out_dir)
    print(f'wrote {md} and {len(figs)} figures')
    for s in results['truss']:
        print(f'truss B = {s["hinge_stiffness"] * 1e3:g} mN m/rad: ko_c/B = {s["ko_c_over_b"]:.4f} '
              f'(paper {CEP_KO_C_OVER_B:.4f}, {_rel(s["ko_c_over_b"], CEP_KO_C_OVER_B)}), '
              f'exponent {s["exponent"]:.3f} (paper 0.5)')
    wk = results['walker']
    print(f'walker (ko = {wk["ko_nm_per_rad"] * 1e3:g} mN m/rad): velocity toward the lean increasing with phi: '
          f'{"yes" if wk["increasing_with_phi"] else "no"} (paper: yes)')
    for r in wk.get('window', {}).get('rows', []):
        print(f'walker window (ko = {r["ko_nm_per_rad"] * 1e3:g} mN m/rad, mu = {r["friction_coefficient"]:g}): '
              f'|v| at phi = 0 <= {r["at_zero_tilt_m_s"] * 1e3:.3f} mm/s, speed toward the lean '
              + (f'growing with phi up to {r["increasing_up_to_rad"]:g} rad' if r['increasing_up_to_rad'] > 0
                 else 'not growing from phi = 0 to the next tilt')
              + f' (grid to {WALKER_WINDOW_TILT[-1]:g})')
    st = wk.get('stability')
    if st:
        b, gp = st['base'], st.get('gamma_for_paper_onset')
        print('walker lean (rigid-arm model, phi = %g rad): unstable from ko = %s mN m/rad (paper walks at %g)%s' % (
            st['tilt_rad'], f"{b['onset_ko_nm_per_rad'] * 1e3:.1f}" if b['onset_ko_nm_per_rad'] else '> 40',
            st['paper_ko_nm_per_rad'] * 1e3,
            f"; onset at the paper's ko needs Gamma ~ {gp * 1e3:.1f} mN m s/rad (scenario {b['hinge_damping'] * 1e3:g})"
            if gp else ''))
    print(f'kick recovery within 5 %: {"yes" if results["kicks"]["summary"]["all_recovered"] else "no"}')
    dg = results['digger']
    print('digger hole width: ' + ', '.join(f'ko = {d["ko_nm_per_rad"] * 1e3:+.1f} mN m/rad: '
                                             f'{d["hole_width_mean_m"] * 1e3:.1f} +- {d["hole_width_sd_m"] * 1e3:.1f} mm'
                                             for d in dg.values()))
    return 0
