"""Observables from synthetic trajectories (pure: no engine, no ROS)."""
from __future__ import annotations

import math

import numpy as np

from oddchain_nodes.core.analysis import Trajectory, locomotion_observables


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
    assert abs(locomotion_observables(tr, (1.0, 0.0), 0.0, [0, 1, 2])['velocity_m_s']) < 1e-4


def test_drift_under_a_stroke_is_measured():
    v = locomotion_observables(_sliding_chain(v=2e-3, amp=0.05, freq=0.1), (1.0, 0.0), 0.0, [0, 1, 2])['velocity_m_s']
    assert abs(v - 2e-3) < 2e-4
    # No oscillation at all: the plain fit.
    v = locomotion_observables(_sliding_chain(v=-1e-3, amp=0.0, freq=0.1), (1.0, 0.0), 0.0, [0, 1, 2])['velocity_m_s']
    assert abs(v + 1e-3) < 1e-9
