"""The vertex controller's torque law (paper eq. "TorqueAngle", SI eq. "tau"): one pure function.

Shared by the engine's in-process (``--transport local``) mode and the vertex node, so that both
compute bit-identical torques from the same angles.

Sign convention (the paper's, SI Sec. "Discrete simulations"): the motor torque *adds to the
hinge's angular tension* tau_a = B dtheta_a + Gamma dtheta_dot_a + tau_motor_a, and

    tau_motor_i = clip( k^o (dtheta_{i+1} - dtheta_{i-1}) + B_d dtheta_i , -tau_max, +tau_max ).

The optional digital stiffness B_d therefore enters with the same sign as the hinge's B (it is a
restoring term; DESIGN.md writes it as "-B_d dtheta" in the applied-torque sign). End rules (paper
Methods "Buckled chain"): a neighbour that does not exist or has no hinge counts as dtheta = 0; a
vertex without a hinge (a free or clamped chain end) or a disabled one gives tau = 0.
"""
from __future__ import annotations

import math

#: Calibration of the motors' digital gain: 1 bit of k^o or B_d is 846 mN m/rad (paper Methods).
NEWTON_METRE_PER_RAD_PER_BIT = 0.846


def bits_to_si(value_bits: float) -> float:
    """Digital gain [bit] -> SI [N m/rad]."""
    return value_bits * NEWTON_METRE_PER_RAD_PER_BIT


def si_to_bits(value_si: float) -> float:
    """SI gain [N m/rad] -> digital gain [bit]."""
    return value_si / NEWTON_METRE_PER_RAD_PER_BIT


def odd_torque(dtheta_prev: float, dtheta_self: float, dtheta_next: float, ko: float, tau_max: float,
               digital_stiffness: float = 0.0, enabled: bool = True) -> tuple[float, bool]:
    """Saturated odd torque of one vertex.

    Args:
        dtheta_prev, dtheta_self, dtheta_next: angle deviations theta - theta0 [rad] of vertex i-1, i,
            i+1 (0.0 for a missing neighbour or one without a hinge).
        ko: non-reciprocity k^o [N m/rad].
        tau_max: motor saturation [N m], > 0.
        digital_stiffness: B_d [N m/rad].
        enabled: False for a disabled motor or a vertex without a hinge.

    Returns:
        (torque [N m], saturated): the clipped torque and whether clipping was active.
    """
    if not enabled:
        return 0.0, False
    raw = ko * (dtheta_next - dtheta_prev) + digital_stiffness * dtheta_self
    if not math.isfinite(raw):
        return 0.0, True
    return saturate(raw, tau_max)


def saturate(raw: float, tau_max: float) -> tuple[float, bool]:
    """The motor's saturation: ``raw`` clipped to +-tau_max, and whether clipping was active."""
    if raw > tau_max:
        return tau_max, True
    if raw < -tau_max:
        return -tau_max, True
    return raw, False


def chain_torques(dtheta, has_hinge, ko, tau_max, digital_stiffness=0.0, enabled=None, laws=None, tick=0):
    """All vertices' torques at once, by calling :func:`odd_torque` per vertex (local transport).

    ``dtheta`` and ``has_hinge`` are sequences over vertices; ``ko``, ``tau_max``,
    ``digital_stiffness`` and ``enabled`` may be scalars or per-vertex sequences. ``laws``, if given,
    holds each vertex's law (:mod:`sim_bridge.controller`), called with ``tick`` instead of
    :func:`odd_torque`, with the same end rules. Returns (torques list, saturated list).
    """
    n = len(dtheta)

    def per(v, i):
        return v[i] if hasattr(v, '__len__') else v

    torques, saturated = [0.0] * n, [False] * n
    for i in range(n):
        prev = dtheta[i - 1] if i > 0 and has_hinge[i - 1] else 0.0
        nxt = dtheta[i + 1] if i + 1 < n and has_hinge[i + 1] else 0.0
        on = bool(has_hinge[i]) and (True if enabled is None else bool(per(enabled, i)))
        if laws is not None and on:
            torques[i], saturated[i] = laws[i](tick, prev, dtheta[i], nxt, per(ko, i), per(tau_max, i),
                                               per(digital_stiffness, i))
        else:
            torques[i], saturated[i] = odd_torque(prev, dtheta[i], nxt, per(ko, i), per(tau_max, i),
                                                  per(digital_stiffness, i), on)
    return torques, saturated
