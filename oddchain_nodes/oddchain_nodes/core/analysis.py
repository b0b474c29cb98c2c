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

    def window(self, fraction: float = TRANSIENT_FRACTION) -> slice:
        return slice(int(len(self.t) * fraction), len(self.t))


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


def truss_observables(tr: Trajectory, hinge_stiffness: float, hinge_damping: float, ko: float) -> dict:
    """Snapping or static, frequency, theta_S peak to peak, for the 4-vertex truss."""
    w = tr.window()
    th_s = 0.5 * (tr.dtheta[w, 0] + tr.dtheta[w, -1])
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
        'ko_over_b': ko / hinge_stiffness,
    }


def generic_observables(tr: Trajectory) -> dict:
    w = tr.window()
    com = tr.positions[:, :, :].mean(axis=1)
    dt = float(np.median(np.diff(tr.t))) if len(tr.t) > 1 else 0.0
    normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
    return {
        'com_displacement_m': [float(c) for c in (com[-1] - com[0])] if len(com) else [0.0, 0.0],
        'dtheta_rms_rad': float(np.sqrt(np.mean(tr.dtheta[w] ** 2))) if len(tr.t) else 0.0,
        'dominant_frequency_hz': dominant_frequency(com[w] @ normal, dt) if dt > 0 else 0.0,
        'max_abs_torque_nm': float(np.max(np.abs(tr.torques))) if len(tr.t) else 0.0,
    }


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
