"""The line ``run`` (and ``analyze``) ends a run's figures with: what the run found, in words, beside
what the paper says of the same experiment. Pure: a scenario and a summary in, a string out.

One function per kind of analysis (the scenario's ``analysis``); :func:`verdict` picks it. The
paper's statements are quoted from its text (figures and Methods), which gives numbers only for the
truss's threshold (1/(2 sqrt 5), its theory) and the response time's bound (50 ms); the other
experiments are stated in words, and where ours differs from the paper the line says where the
README explains it (Known gaps). ``None`` where a run has nothing to judge (stopped before its first
tick, or no observable of its kind).
"""
from __future__ import annotations

import math
from typing import Any, Optional

#: The 4-vertex odd truss's critical exceptional point (paper Methods Sec. 2, eq. ThresholdSI).
PAPER_KO_C_OVER_B = 1.0 / (2.0 * math.sqrt(5.0))


def papers_threshold_applies(scn: Any) -> bool:
    """Whether the paper's threshold (PAPER_KO_C_OVER_B) is this run's: an odd truss (no follower
    forces) of 4 vertices, the one its theory is of. ``run --json`` sets it beside such a run only."""
    return scn.analysis == 'truss' and not scn.chain.follower_force and scn.chain.n_vertices == 4


def truss(summary: dict, n_vertices: int) -> str:
    """Snapping or static (with its mean theta_S and theta_A: buckled, polarised), beside the paper's
    threshold, which is the 4-vertex truss's (:func:`papers_threshold_applies`)."""
    if summary['snapping']:
        state = 'self-snapping'
    else:
        s, a = (round(summary.get(k, 0.0), 3) + 0.0 for k in ('theta_s_mean_rad', 'theta_a_mean_rad'))   # no -0.000
        state = f'static (theta_S {s:+.3f} rad, theta_A {a:+.3f} rad)'
    part = (f' in the {summary.get("sim_time_s", 0):.2f} s run before the interruption'
            if summary.get('interrupted') else '')
    paper = f'ko_c/B = 1/(2 sqrt 5) = {PAPER_KO_C_OVER_B:.3f}'
    if n_vertices == 4:
        paper = f'paper: snapping above {paper}'
    else:
        paper = f'the paper\'s {paper} is the 4-vertex truss\'s threshold, not that of {n_vertices} vertices'
    return f'{state} at ko/B = {summary.get("ko_over_b", 0):.3f}{part}; {paper}'


def follower(summary: dict, force_n: float) -> str:
    peak = summary.get('theta_s_peak_to_peak_rad', 0.0)
    if summary['snapping']:
        return (f'oscillating at {summary.get("snap_frequency_hz", 0):.3g} Hz under follower forces of {force_n:g} N; '
                'the SI finds a critical exceptional point')
    return (f'no oscillation (theta_S peak to peak {peak:.2g} rad) under follower forces of {force_n:g} N; the SI '
            'finds a critical exceptional point, which the SI\'s own model does not have (README, Known gaps: '
            'follower truss)')


def wave(summary: dict, ko: float, n_vertices: int) -> Optional[str]:
    if 'wave_direction' not in summary:
        return None
    d = summary['wave_direction']
    state = ('the bump stays where it was kicked' if d == 0 else
             f'the bending travels toward vertex {0 if d < 0 else n_vertices - 1} '
             f'({summary.get("wave_travel_vertices", 0):+.2f} vertices, asymmetry {summary.get("wave_asymmetry", 0):+.2f})')
    return (f'{state} at ko = {ko * 1e3:+g} mN m/rad; paper: the bending travels one way, and the way '
            'flips with the sign of ko (Fig. 2)')


def _moving(summary: dict) -> str:
    return (f'{summary["gait"]} at {summary["velocity_m_s"] * 1e3:+.2f} mm/s '
            f'({summary.get("velocity_bl_s", 0):+.4f} body lengths/s)')


def crawler(summary: dict) -> Optional[str]:
    if 'gait' not in summary:
        return None
    paper = ('paper: it moves the way its shape wave runs, faster with ko and then bouncing (Fig. 4c; '
             'no speeds in the text)')
    if summary['gait'] == 'at rest':
        return f'at rest; {paper}'
    d, v = summary.get('shape_wave_direction', 0), summary['velocity_m_s']
    same = 'yes' if d != 0 and d * v > 0 else 'no'
    return f'{_moving(summary)}, the way its shape wave runs ({d:+d}): {same}; {paper}'


def walker(summary: dict, tilt_rad: float, ko: float) -> Optional[str]:
    if 'gait' not in summary:
        return None
    paper = ('paper: no net motion at phi = 0, toward the tilt at phi > 0 with a speed that grows with phi, '
             'at ko = 8.46 mN m/rad (Fig. 4h; ours differs: README, Known gaps, walker)')
    if summary['gait'] == 'at rest':
        return f'at rest at phi = {tilt_rad:g} rad, ko = {ko * 1e3:g} mN m/rad; {paper}'
    v = summary['velocity_m_s']
    if tilt_rad == 0:       # which way a walk at phi = 0 goes is its initial kick's (the mirror broken)
        where = 'with no lean to walk toward'
    else:                   # phi > 0 puts the foot at +x of the clamp: the chain leans toward -x
        where = 'toward the lean' if v * tilt_rad < 0 else 'away from the lean'
    return (f'{_moving(summary)} along the rail, {where} (phi = {tilt_rad:g} rad, ko = {ko * 1e3:g} mN m/rad, '
            f'stroke {summary.get("com_stroke_m", 0) * 1e3:.1f} mm); {paper}')


def kick_recovery(summary: dict) -> Optional[str]:
    rows = summary.get('kick_recovery')
    if not rows:
        return None
    ratios = ', '.join(f'{r["ratio"]:.3f}' for r in rows)
    back = sum(bool(r['recovered']) for r in rows)
    return (f'{back} of {len(rows)} kicks recovered (amplitude after / before: {ratios}); paper: the '
            'crawler returns to the same limit cycle after each perturbation (Fig. S-Robustness)')


def response_time(summary: dict) -> Optional[str]:
    rt = summary.get('response_time_s')
    bound = summary.get('paper_response_bound_s', 0.05)
    if rt is None:
        return f'the neighbour did not react within the run; paper: within {bound * 1e3:g} ms (Methods)'
    within = 'within' if rt <= bound else 'beyond'
    how = ('; lockstep: in the kick\'s own tick by construction, --clock realtime measures the latency'
           if summary.get('clock') == 'lockstep' else '')
    return (f'the neighbour reacted {rt * 1e3:.0f} ms after the kick (resolution '
            f'{summary.get("response_resolution_s", 0) * 1e3:g} ms{how}), {within} the paper\'s '
            f'{bound * 1e3:g} ms bound (Methods, the 2-unit impulse test)')


def digger(summary: dict, ko: float) -> Optional[str]:
    if 'hole_width_m' not in summary:
        return None
    return (f'a hole {summary["hole_width_m"] * 1e3:.1f} mm wide, {summary.get("beads_displaced", 0)} beads '
            f'displaced, shape wave {summary.get("shape_wave_direction", 0):+d} at ko = {ko * 1e3:+g} mN m/rad; '
            'paper: the sign of ko sets the width (waves that run into the pile burrow a narrower hole, waves '
            'from it sweep a wider one; no widths in the text; one seed here: the report compares seeds)')


def buckled(summary: dict) -> Optional[str]:
    if 'dominant_frequency_hz' not in summary:
        return None
    state = ('at rest' if summary.get('at_rest') else
             f'moving at {summary["dominant_frequency_hz"]:.3g} Hz (centre of mass), hinges swinging by '
             f'{summary.get("hinge_swing_rad", 0):.2f} rad')
    return (f'{state}; paper: persistent snapping, its modes a_1 and a_2 dominant and out of phase (Fig. 1: '
            'the modes come from the recording, run --plots DIR or analyze)')


def verdict(scn: Any, summary: dict) -> Optional[str]:
    """The line for ``scn``'s run (``scn``: a core.scenario.Scenario), or None (nothing to judge)."""
    kind, chain = scn.analysis, scn.chain
    if summary.get('ticks') == 0:
        return None
    if kind == 'truss':
        if 'snapping' not in summary:           # a run stopped before its first tick
            return None
        return follower(summary, chain.follower_force) if chain.follower_force else truss(summary, chain.n_vertices)
    if kind == 'wave':
        return wave(summary, chain.ko, chain.n_vertices)
    if kind == 'locomotion':
        return walker(summary, chain.tilt, chain.ko) if chain.slide_end else crawler(summary)
    if kind == 'kick_recovery':
        return kick_recovery(summary)
    if kind == 'response_time':
        return response_time(summary)
    if kind == 'digger':
        return digger(summary, chain.ko)
    if kind == 'generic' and scn.name == 'buckled-chain':     # a generic scenario of one's own: no paper to cite
        return buckled(summary)
    return None


__all__ = ['PAPER_KO_C_OVER_B', 'papers_threshold_applies', 'verdict']
