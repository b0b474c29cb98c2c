"""Observables of a run, from a time series of vertex positions and angles (pure, no ROS).

Works on any source of trajectories: the engine's ground truth (local or DDS runs) or, later, tracked
markers from a recording. Conventions (paper Methods Sec. 2): theta_S = (dtheta_L + dtheta_R)/2 and
theta_A = dtheta_L - dtheta_R of the truss's outer vertices; the snapping frequency is the dominant
frequency of the centre of mass motion *across* the chain (the along-chain motion oscillates at twice
that frequency, by the up/down symmetry).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Fraction of the run discarded as transient before the observables are measured.
TRANSIENT_FRACTION = 0.5


def turning_angles(pos: np.ndarray) -> np.ndarray:
    """theta - pi at each vertex from positions (..., N, 2): the counter-clockwise turn between
    its two bonds (the engine's convention, flat = pi); 0 at the two ends."""
    pos = np.asarray(pos, float)
    b = pos[..., 1:, :] - pos[..., :-1, :]
    cross = b[..., :-1, 0] * b[..., 1:, 1] - b[..., :-1, 1] * b[..., 1:, 0]
    dot = np.einsum('...ij,...ij->...i', b[..., :-1, :], b[..., 1:, :])
    out = np.zeros(pos.shape[:-1])
    out[..., 1:-1] = np.arctan2(cross, dot)
    return out


@dataclass
class Trajectory:
    t: np.ndarray            # (T,) [s]
    positions: np.ndarray    # (T, N, 2) [m]
    dtheta: np.ndarray       # (T, N) theta - theta0 [rad]
    torques: np.ndarray      # (T, N) motor torques [N m]
    chain_direction: np.ndarray   # unit vector along the rest chain
    source: str = 'ground truth'
    filled_frames: int = 0   # samples interpolated where frames were missing (tracked markers)

    def window(self, fraction: float = TRANSIENT_FRACTION) -> slice:
        """The analysis window: the samples from ``fraction`` of the run's time span on. In time, not in
        samples: where samples are missing unevenly (frames a tracker dropped) a cut by count moved the
        window later by half the frames missing before it (2026-12-22: 2.05 s instead of 2.01 s). On
        uniform samples both cuts are the same sample. 1 ns of slack for times rebuilt from stamps."""
        if len(self.t) == 0:
            return slice(0, 0)
        start = self.t[0] + fraction * (self.t[-1] - self.t[0])
        return slice(int(np.argmax(self.t >= start - 1e-9)), len(self.t))


def robust_growth(values) -> float:
    """How much a series grew from its first to its last sample along its trend: the Theil-Sen slope
    (median of the pairwise slopes, ``scipy.stats.theilslopes``) times the span. A steady build-up
    (a growing queue) counts in full; a few outliers barely move it. 0 for < 8 samples."""
    from scipy.stats import theilslopes
    v = np.asarray(values, float)
    if len(v) < 8:
        return 0.0
    # O(n^2) pairs: a long series is thinned evenly to 400 samples.
    idx = np.unique(np.linspace(0, len(v) - 1, min(len(v), 400)).round().astype(int))
    return float(theilslopes(v[idx], idx)[0] * (len(v) - 1))


def dominant_frequency(signal: np.ndarray, dt: float) -> float:
    """Dominant frequency [Hz] of a uniformly sampled signal (Hann window, parabolic peak refinement)."""
    x = np.asarray(signal, float) - np.mean(signal)
    n = len(x)
    if n < 8 or not np.any(np.abs(x) > 0):
        return 0.0
    spec = np.abs(np.fft.rfft(x * np.hanning(n)))
    spec[0] = 0.0
    k = int(np.argmax(spec))
    if 0 < k < len(spec) - 1:
        a, b, c = np.log(spec[k - 1] + 1e-300), np.log(spec[k] + 1e-300), np.log(spec[k + 1] + 1e-300)
        denom = a - 2 * b + c
        k = k + (0.5 * (a - c) / denom if denom != 0 else 0.0)
    return float(k / (n * dt))


def value_in_force(default: float, changes, t) -> np.ndarray:
    """A setting's value at each tick start time ``t`` [s]: ``default``, then each change ``(t_k, v_k)``
    (in time order: a schedule's ``set`` events, the live ones) from the tick at t_k on."""
    t = np.asarray(t, float)
    out = np.full(t.shape, float(default))
    for tk, v in changes:
        out[t >= float(tk) - 1e-12] = float(v)
    return out


def changed_in_window(tr: 'Trajectory', series: dict) -> list[str]:
    """The names of the settings (name -> :func:`value_in_force` series) that change within the
    analysis window: figures labelled with their final value then mix two settings."""
    w = tr.window()
    return [k for k, v in series.items() if np.ptp(np.asarray(v)[w]) > 0] if len(tr.t) else []


def truss_observables(tr: Trajectory, hinge_stiffness: float, hinge_damping: float, ko: float,
                      outer: tuple[int, int] = (0, -1)) -> dict:
    """Snapping or static, frequency, theta_S peak to peak and mean, the mean of theta_A, for the truss
    (the paper's has 4 vertices; a chain of another length gets the same figures of its end hinges).

    ``outer``: the vertices whose angles are theta_L and theta_R (the first and last hinge);
    theta_S = (dtheta_L + dtheta_R) / 2 (buckling), theta_A = (dtheta_L - dtheta_R) / 2 (polarisation:
    non-zero in the static state once ko != 0, paper Fig. 3).
    """
    w = tr.window()
    th_s = 0.5 * (tr.dtheta[w, outer[0]] + tr.dtheta[w, outer[1]])
    th_a = 0.5 * (tr.dtheta[w, outer[0]] - tr.dtheta[w, outer[1]])
    dt = float(np.median(np.diff(tr.t))) if len(tr.t) > 1 else 0.0
    crossings = int(np.sum(np.diff(np.sign(th_s)) != 0)) if len(th_s) > 1 else 0
    ptp = float(np.ptp(th_s)) if len(th_s) else 0.0
    snapping = crossings >= 2 and ptp > 0.5 * float(np.max(np.abs(th_s)))
    normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
    com_across = tr.positions[w].mean(axis=1) @ normal
    f = dominant_frequency(com_across, dt) if snapping and dt > 0 else 0.0
    return {
        'snapping': bool(snapping),
        'snap_frequency_hz': f,
        'snap_frequency_source': 'FFT of the centre of mass displacement across the chain',
        'omega_gamma_over_b': 2 * math.pi * f * hinge_damping / hinge_stiffness,
        'theta_s_peak_to_peak_rad': ptp,
        'theta_s_mean_rad': float(np.mean(th_s)) if len(th_s) else 0.0,
        'theta_s_sign_changes': crossings,
        'theta_a_mean_rad': float(np.mean(th_a)) if len(th_a) else 0.0,
        'ko_over_b': ko / hinge_stiffness,
    }


def generic_observables(tr: Trajectory, tau_max=None, motors=None, encoder_count_rad=None) -> dict:
    """Centre-of-mass displacement, rms hinge angle and dominant frequency (analysis window), the
    largest torque; with ``tau_max`` [N m] (one value, or one per tick where a schedule changes it)
    also ``saturated_fraction``: the share of (tick, motor) pairs of the analysis window whose torque
    is at the saturation (|tau| >= tau_max), over ``motors`` (the vertices whose motors run; default
    all), as the paper says its walker's and digger's motors are saturated during their strokes.

    With ``encoder_count_rad`` (one count [rad]) also ``at_rest``: no hinge swings by more than
    REST_SWING_COUNTS counts (:func:`hinge_swing`, the locomotion analysis's rule). A chain at rest
    has ``dominant_frequency_hz`` 0: the FFT's peak of a resting chain is a decayed transient or a
    dither (2026-12-24, local 40 s runs: 0.26 Hz for the walker resting in its lean at the paper's
    ko, its hinges swinging by 0.21 counts; 2.3 Hz for the crawler at ko = 0, 20 s)."""
    w = tr.window()
    com = tr.positions[:, :, :].mean(axis=1)
    dt = float(np.median(np.diff(tr.t))) if len(tr.t) > 1 else 0.0
    normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
    swing = hinge_swing(tr.dtheta[w])
    at_rest = is_at_rest(swing, encoder_count_rad)
    out = {
        'com_displacement_m': [float(c) for c in (com[-1] - com[0])] if len(com) else [0.0, 0.0],
        'dtheta_rms_rad': float(np.sqrt(np.mean(tr.dtheta[w] ** 2))) if len(tr.t) else 0.0,
        'dominant_frequency_hz': dominant_frequency(com[w] @ normal, dt) if dt > 0 and not at_rest else 0.0,
        'max_abs_torque_nm': float(np.max(np.abs(tr.torques))) if tr.torques.size else 0.0,
        'hinge_swing_rad': swing,
    }
    if encoder_count_rad is not None:
        out['at_rest'] = bool(at_rest)
    if tau_max is not None and len(tr.t):
        cols = list(range(tr.torques.shape[1])) if motors is None else list(motors)
        tq = np.abs(tr.torques[w][:, cols])
        bound = np.broadcast_to(np.asarray(tau_max, float), tr.t.shape)[w][:, None]
        out['saturated_fraction'] = float(np.mean(tq >= bound * (1 - 1e-12))) if tq.size else 0.0
    return out


#: A wave "travels" when the centroid of dtheta^2 moves by more than this many vertices.
WAVE_MIN_TRAVEL = 1.0


def wave_observables(tr: Trajectory, kick_vertex: int) -> dict:
    """Direction of a kick's flexural wave (paper Fig. 2): where the bending goes after the kick.

    Over the first half of the run (the wave, before it fills the chain): the centroid of
    dtheta_i^2 along the chain (in vertex indices), its travel and mean speed; and the asymmetry
    (R - L)/(R + L) of the bending energy on either side of the kicked vertex. Direction +1: toward
    vertex N-1; -1: toward vertex 0; 0: no travel (a passive chain's bump decays in place).
    """
    w = slice(0, max(2, len(tr.t) // 2))
    d2 = tr.dtheta[w] ** 2
    idx = np.arange(d2.shape[1])
    tot = d2.sum(axis=1)
    ok = tot > 0
    if ok.sum() < 2:
        return {'wave_direction': 0, 'wave_travel_vertices': 0.0, 'wave_speed_vertices_per_s': 0.0,
                'wave_asymmetry': 0.0, 'kick_vertex': int(kick_vertex)}
    c = (d2[ok] @ idx) / tot[ok]
    t = tr.t[w][ok]
    speed = float(np.polyfit(t, c, 1)[0])
    travel = float(c[-1] - c[0])
    right = float(d2[:, kick_vertex + 1:].sum())
    left = float(d2[:, :kick_vertex].sum())
    direction = 0 if abs(travel) < WAVE_MIN_TRAVEL else (1 if travel > 0 else -1)
    return {'wave_direction': direction, 'wave_travel_vertices': travel, 'wave_speed_vertices_per_s': speed,
            'wave_asymmetry': (right - left) / (right + left) if right + left > 0 else 0.0,
            'kick_vertex': int(kick_vertex)}


#: A gait is "bouncing" (paper Fig. 4c: both limbs leave the substrate) when no vertex touches the
#: ground for more than this fraction of the analysed time; "crawling" otherwise; and "at rest" when no
#: hinge angle swings by more than REST_SWING_COUNTS encoder counts (:func:`locomotion_observables`).
BOUNCING_AIRBORNE_FRACTION = 0.5

#: A chain is at rest when no hinge angle swings by more than this many encoder counts (5th to 95th
#: percentile over the analysed window): +-1 count, the dither that the motors' feedback on quantised
#: angles can keep up in a resting chain (the walker resting in its lean at ko = -19 mN m/rad swings
#: by 0.68-1.04 counts at 0.69 Hz; its centre of mass by 0.02 mm). In runs that move, the hinge that
#: swings most swings by 11 counts and more (2026-12-24: the walker at ko = 16 mN m/rad, a 0.8 mm
#: stroke, 11.3; the crawler 770).
REST_SWING_COUNTS = 2.0


def hinge_swing(dtheta: np.ndarray) -> float:
    """The largest swing of a hinge angle [rad]: 5th to 95th percentile, over the samples (rows) of
    ``dtheta``, the hinge that swings most (0 for no samples)."""
    d = np.asarray(dtheta, float)
    return float(np.max(np.percentile(d, 95, axis=0) - np.percentile(d, 5, axis=0))) if d.size else 0.0


def is_at_rest(swing_rad: float, encoder_count_rad: float | None) -> bool:
    """A chain whose largest hinge swing (:func:`hinge_swing`) is at most REST_SWING_COUNTS encoder
    counts of ``encoder_count_rad`` [rad] is at rest; never without a count."""
    return encoder_count_rad is not None and swing_rad <= REST_SWING_COUNTS * encoder_count_rad


def phase_lag(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[float, float]:
    """(frequency [Hz], phase of b relative to a [rad] in (-pi, pi]) at a's dominant frequency.

    Negative: b lags a (b(t) ~ a(t - tau)), so a disturbance runs from a to b.
    """
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    win = np.hanning(len(a))
    fa, fb = np.fft.rfft(a * win), np.fft.rfft(b * win)
    if len(fa) < 3 or not np.any(np.abs(fa[1:]) > 0):
        return 0.0, 0.0
    k = int(np.argmax(np.abs(fa[1:]))) + 1
    return float(k / (len(a) * dt)), float(np.angle(fb[k] / fa[k])) if fa[k] != 0 else 0.0


def _cycle_averaged(t: np.ndarray, x: np.ndarray, swing: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """x averaged over one period of the dominant oscillation of ``swing`` (x about its linear trend) by
    a moving average, with the times of the averages; unchanged where the period leaves fewer than a
    quarter of the samples to fit."""
    f = dominant_frequency(swing, dt)
    n = int(round(1.0 / (f * dt))) if f > 0 else 0
    if n < 2 or n > 0.75 * len(x):
        return t, x
    c = np.cumsum(np.concatenate(([0.0], x)))
    avg = (c[n:] - c[:-n]) / n
    return t[n - 1:] - 0.5 * (n - 1) * dt, avg


def net_velocity(t: np.ndarray, x: np.ndarray, swing: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """(velocity, times, x averaged) of a position ``x`` [m] sampled at ``t`` [s] (evenly): x is first
    averaged over one period of its own dominant oscillation about its linear trend (``swing``: x
    less that trend, computed here unless the caller has it), so that a back-and-forth stroke with a
    fraction of a cycle in the window does not pass for net motion; the velocity is the slope of a
    linear fit of that average. The run's locomotion velocity, a recording's velocity along the chain
    and its locomotion figure all use it."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if len(t) < 3:
        return 0.0, t, x
    dt = float(np.median(np.diff(t)))
    if swing is None:
        swing = x - np.polyval(np.polyfit(t, x, 1), t)
    ta, xa = _cycle_averaged(t, x, swing, dt)
    return float(np.polyfit(ta, xa, 1)[0]), ta, xa


def locomotion_axis(slide_end: str, slide_direction, chain_direction) -> tuple[str, np.ndarray]:
    """(name, unit vector) of what a chain's locomotion is measured along: the rail for a chain whose
    clamp slides on one (the walker walks along it), else the chain's rest direction (the crawler)."""
    name, axis = ('the rail', slide_direction) if slide_end else ('the chain', chain_direction)
    axis = np.asarray(axis, float)
    return name, axis / np.linalg.norm(axis)


def locomotion_observables(tr: Trajectory, axis, ground_y: float, free_vertices: list[int],
                           encoder_count_rad: float, moving_gait: str = 'crawling') -> dict:
    """Locomotion over the analysed window (crawler, walker; paper Fig. 4).

    velocity: :func:`net_velocity` of the centre of mass along ``axis`` (unit vector) [m/s], and in
    body lengths (N - 1 arms) per second; shape-wave direction: the phase
    of the transverse motion of the last free vertex relative to the first, +1 when the wave runs toward vertex N-1 (the last lags);
    airborne fraction: time with no vertex in contact (below the ground line) and the gait it implies
    ("at rest", "bouncing", else ``moving_gait``: "crawling" for the crawler, "stepping" for a chain
    whose clamp slides on a rail, the walker, whose stroke is the paper's "stepping motion" whether
    or not it walks: its net motion is the velocity);
    frequency: dominant frequency of the first free vertex's angle;
    com_stroke_m: the back-and-forth of the centre of mass along ``axis`` about its linear trend (5th
    to 95th percentile) [m]: a chain that steps forward and back by the same amount has a stroke and
    no velocity; ground_slip_m: the distance the vertices on the ground slid along ``axis``, summed
    over the window and the vertices [m]: net motion needs some slip (or a lift-off).
    hinge_swing_rad: the largest swing of a hinge angle over the window (5th to 95th percentile)
    [rad]. Up to REST_SWING_COUNTS x ``encoder_count_rad`` (one count: 2 pi / encoder_counts) the
    robot's own encoders see at most a one-count dither: the gait is then "at rest", and
    frequency_hz and shape_wave_direction are 0 (what an FFT finds in such a signal is a dither, a
    decayed transient or round-off: 0.25 Hz for the walker resting in its lean at the paper's ko,
    0.1 Hz for the passive crawler; shape_wave_phase_rad is still that FFT's). A trajectory from
    tracked markers has the camera's noise in its angles (0.8 mm over a 75 mm arm, ~7 counts), so a
    resting chain seen only by the camera is not found at rest.
    """
    w = tr.window()
    t = tr.t[w]
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    out: dict = {}
    if len(t) < 8:
        return out
    dt = float(np.median(np.diff(t)))
    com = tr.positions[w].mean(axis=1) @ axis
    swing = com - np.polyval(np.polyfit(t, com, 1), t)      # also the stroke below
    v = net_velocity(t, com, swing)[0]
    body = float(np.sum(np.linalg.norm(np.diff(tr.positions[0], axis=0), axis=1)))
    out.update({'velocity_m_s': v, 'velocity_bl_s': v / body if body > 0 else 0.0,
                'displacement_m': float(com[-1] - com[0])})
    contact = tr.positions[w, :, 1] < ground_y
    step = np.abs(np.diff(tr.positions[w] @ axis, axis=0))          # per sample and vertex [m]
    both = contact[1:] & contact[:-1]                                 # on the ground at both ends of the step
    out.update({'com_stroke_m': float(np.percentile(swing, 95) - np.percentile(swing, 5)),
                'ground_slip_m': float(step[both].sum())})
    airborne = float(np.mean(~contact.any(axis=1)))
    swing_rad = hinge_swing(tr.dtheta[w])
    at_rest = is_at_rest(swing_rad, encoder_count_rad)
    out.update({'airborne_fraction': airborne, 'hinge_swing_rad': swing_rad,
                'gait': 'at rest' if at_rest else 'bouncing' if airborne > BOUNCING_AIRBORNE_FRACTION else moving_gait,
                'contact_fraction_per_vertex': [float(c) for c in contact.mean(axis=0)]})
    if len(free_vertices) >= 2:
        normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
        first, last = free_vertices[0], free_vertices[-1]
        y = tr.positions[w][:, [first, last]] @ normal
        f, lag = phase_lag(y[:, 0], y[:, 1], dt)
        out.update({'frequency_hz': 0.0 if at_rest else dominant_frequency(tr.dtheta[w, first], dt),
                    'shape_wave_phase_rad': lag,
                    'shape_wave_direction': 0 if at_rest or abs(lag) < 0.1 or abs(lag) > math.pi - 0.1 else
                    (1 if lag < 0 else -1)})
    return out


#: A kicked limit cycle has recovered when its amplitude is back within this fraction (issue 6: 5 %).
RECOVERY_TOLERANCE = 0.05


def kick_recovery(tr: Trajectory, kick_times: list[float], hinges: list[int], window: float) -> dict:
    """Limit-cycle amplitude before each kick and after it (paper Fig. S-Robustness).

    Amplitude: the oscillation of dtheta (standard deviation in time, RMS over ``hinges``) in a window
    of ``window`` seconds (a few periods). For
    kick k: 'before' is the window ending at the kick, 'after' the window ending at the next kick (or
    at the end of the run); the kick's size is the largest jump of a hinge angle across it; recovered = |after / before - 1| <= RECOVERY_TOLERANCE. The window must fit between kicks.
    """
    t = tr.t
    d = tr.dtheta[:, hinges]

    def amp(t1: float) -> float:
        sel = (t >= t1 - window) & (t < t1)
        return float(np.sqrt(np.mean(np.var(d[sel], axis=0)))) if sel.sum() > 1 else 0.0

    rows = []
    ends = list(kick_times[1:]) + [float(t[-1]) + 1e-9]
    for tk, te in zip(kick_times, ends):
        before, after = amp(tk), amp(te)
        ratio = after / before if before > 0 else 0.0
        i = int(np.searchsorted(t, tk))        # the first sample at or after the kick
        jump = float(np.max(np.abs(d[min(i + 1, len(t) - 1)] - d[max(i - 1, 0)]))) if len(t) > 2 else 0.0
        rows.append({'t_kick_s': float(tk), 'kick_dtheta_jump_rad': jump, 'amplitude_before_rad': before,
                     'amplitude_just_after_rad': amp(min(tk + window, te)), 'amplitude_after_rad': after,
                     'ratio': ratio, 'recovered': bool(abs(ratio - 1) <= RECOVERY_TOLERANCE)})
    return {'kick_recovery': rows, 'all_recovered': bool(rows) and all(r['recovered'] for r in rows),
            'recovery_window_s': window}


#: Hardware bound of the paper's 2-unit impulse test (Methods, Fig. ResponseTime) [s].
PAPER_RESPONSE_BOUND = 0.050


def response_time(tr: Trajectory, t_kick: float, observer: int, period: float) -> dict:
    """When the neighbour of a deflected vertex reacts (paper Methods: sense -> communicate -> actuate).

    From the recording, tick by tick: the recorded torque of a tick is the command the world held
    during it (in realtime mode: what had arrived by the tick's deadline). Response = the first tick at
    or after the kick whose torque on ``observer`` differs from the one held before the kick, minus
    the kick's time; resolution one control period.
    """
    t = tr.t
    k = int(np.searchsorted(t, t_kick - 1e-9))
    if k == 0 or k >= len(t):
        return {'response_time_s': None, 'response_observer': observer}
    before = tr.torques[k - 1, observer]
    changed = np.flatnonzero(np.abs(tr.torques[k:, observer] - before) > 0)
    if not len(changed):
        return {'response_time_s': None, 'response_observer': observer}
    dt = float(t[k + changed[0]] - t_kick)
    return {'response_time_s': dt, 'response_observer': observer, 'response_resolution_s': period,
            'response_within_paper_bound': bool(dt + period <= PAPER_RESPONSE_BOUND),
            'paper_response_bound_s': PAPER_RESPONSE_BOUND}


#: Heights of the hole-width bands, as fractions of the settled bed's surface height.
HOLE_BANDS = (0.2, 0.4, 0.6, 0.8)


def digger_observables(bed) -> dict:
    """The hole a digger leaves in its granular bed (paper Fig. 4f), from the bed's final state.

    hole width: the widest bead-free gap, averaged over bands at HOLE_BANDS of the settled surface
    height; displaced: beads that moved by more than a diameter; excavated width: 10-90 % span of
    where the displaced beads had settled.
    """
    surface = bed.surface_y()
    heights = bed.ymin + np.asarray(HOLE_BANDS) * (surface - bed.ymin)
    return {'hole_width_m': bed.hole_width(heights), 'beads_displaced': bed.displaced(),
            'excavated_width_m': bed.excavated_width(), 'bed_surface_m': surface}
