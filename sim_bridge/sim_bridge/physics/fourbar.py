"""The follower truss (SI Sec. 5) by hand: why it has a rest point for every force with rigid arms,
and why its flat state has no critical exceptional point.

Why it exists
-------------
The ``follower`` scenario (SI Sec. 5) pins the end nodes 0 and 3 of a 4-node truss buckled at
``strain`` and pushes nodes 1-3 with follower forces of magnitude F, each along its bond toward the
previous node, with substrate drag and no odd torques. The SI finds a critical exceptional point;
our engine (arms nearly rigid, k l0^2/B = 1000) never oscillates for F from -10 to 10 N. This module
says why, by hand and without the engine: for rigid arms (the buckled truss) and for the flat state
(compliant arms).

How it works
------------
* **One degree of freedom.** With rigid arms of length l0 and the pinned ends d = 3 l0 (1 - strain)
  apart, the truss is a four-bar linkage. Its configurations form one closed loop: arm 0-1 rocks
  between +-a_max (where nodes 1 and 3 are 2 l0 apart), node 2 on one side of the line 1-3 on the
  way out and on the other side on the way back. Going round the loop is the snapping cycle
  (arch up, S, arch down, the other S).
* **Forces along the loop.** In the overdamped limit the truss moves along the loop at a speed
  proportional to the generalised force g(s) = F Q(s) - B U'(s) (s: arc length of the loop in the
  positions of nodes 1 and 2). Here U = (dtheta_1^2 + dtheta_2^2) / 2 is the hinge energy over B (the
  pinned ends have no hinge) and F Q(s) the follower forces' virtual work per ds. Node 1 moves on a
  circle about node 0, so its force does no work; node 3 is pinned; only node 2's force does.
* **Rest points.** Motion in one dimension with a positive mobility stops where g = 0. It can go
  round the loop for ever (oscillate) only if g never vanishes on it. A zero where g goes from + to
  - along s is a stable rest point.
* **Result.** The follower forces do net work round the loop (-0.41 F l0 per turn at strain 0.04),
  so they are not conservative. But Q changes sign four times on the loop, so for large |F| g
  vanishes near those zeros, and for small |F| near the passive arches. :func:`balance` finds rest
  points for every F it is given; the tests check a range of +-200 B/l0 and that the engine's
  follower truss comes to rest at one of the stable ones. So an oscillation, if there is one, needs
  the compliance of the arms (the SI keeps the arm stiffness k finite); the flat state (below) has
  none either.

The flat state
--------------
The SI classifies the Jacobian of the flat (unbuckled) truss and finds a CEP. :func:`flat_jacobian`
writes that Jacobian for the SI's own model: drag eta on nodes 1 and 2 (its Rayleigh function), hinge
damping Gamma on the two inner hinges (our engine's and the robot's; Gamma = 0 is the SI's case),
arms of stiffness k, compression strain e, follower force F. At the flat equilibrium the arm tensions
are T_01 = -k l0 e - F, T_12 = -k l0 e and T_23 = -k l0 e + F. In units of B / l0 (f = F l0 / B,
c = k l0^2 e / B) and with arms of length l = l0 (1 - e), the transverse stiffness of the symmetric and
antisymmetric modes (y_S, y_A = (y_1 +- y_2) / sqrt 2) is M = diag(1, 9) l0^2/l^2 + [[-c + f/2, -3f/2],
[-f/2, -3c + 3f/2]] l0/l (the follower forces enter both through the tensions and through turning with
the arms). The damping is diagonal in these modes, d = 1 + gamma (1, 9) l0^2/l^2 with
gamma = Gamma / (eta l0^2), and J = -d^-1 M. Its off-diagonal
entries have the same sign, J_SA J_AS = 3 f^2 l0^2 / (4 l^2 d_S d_A) >= 0. So the discriminant
(J_SS - J_AA)^2 / 4 + J_SA J_AS is never negative, and the eigenvalues are real for every F, strain, k
and Gamma. At F = 0 the two can be equal (at c = 4 l0/l without hinge damping), but J is then
diagonal: not an exceptional point. A
CEP needs couplings of opposite signs, as the odd torques give the odd truss. So the SI's Jacobian
(eq. JFollowerForce), whose S-A coupling at F = 0 is not even zero, cannot be that of its own model.
The tests check this Jacobian against the engine's, linearised numerically about its flat state.

Pure numpy, lengths in units of l0, forces in units of B / l0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Balance:
    """Rest points of the rigid follower truss at one force."""
    force_over_b: float               # F l0 / B
    rest_points: int                  # zeros of g on the loop
    stable: list[np.ndarray]          # positions (nodes 0-3, in l0) of the stable rest points
    work_per_turn: float              # follower work round the loop per unit F [l0]
    force_sign_changes: int           # how often the follower forces' generalised force Q changes sign


def loop(strain: float, samples: int = 20001) -> np.ndarray:
    """Positions (K, 4, 2) [l0] of nodes 0-3 round the closed loop of configurations (the first point
    is not repeated at the end)."""
    if not 0 < strain < 1:
        raise ValueError(f'strain = {strain!r} is not allowed: 0 < strain < 1')
    d = 3.0 * (1.0 - strain)
    # node 1 at angle a about node 0; nodes 1 and 3 at most 2 l0 apart: |(cos a - d, sin a)| <= 2
    a_max = np.arccos((1.0 + d * d - 4.0) / (2.0 * d))
    a = a_max * np.sin(np.linspace(-np.pi / 2, np.pi / 2, samples))   # dense near the turning points
    p0, p3 = np.zeros((samples, 2)), np.tile([d, 0.0], (samples, 1))
    p1 = np.stack([np.cos(a), np.sin(a)], 1)
    v = p3 - p1
    r = np.linalg.norm(v, axis=1, keepdims=True)
    h = np.sqrt(np.clip(1.0 - (r / 2) ** 2, 0.0, None))
    n = np.stack([-v[:, 1], v[:, 0]], 1) / r
    out = [np.stack([p0, p1, p1 + v / 2 + sign * h * n, p3], 1) for sign in (1.0, -1.0)]
    return np.concatenate([out[0], out[1][::-1][1:-1]])    # out on one side, back on the other


def _hinge(xa: np.ndarray, xb: np.ndarray, xc: np.ndarray) -> np.ndarray:
    u, w = xb - xa, xc - xb
    return np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0], np.sum(u * w, 1))


def balance(strain: float, force_over_b: float, samples: int = 20001) -> Balance:
    """Rest points of the rigid-arm follower truss at F l0 / B = ``force_over_b``."""
    P = loop(strain, samples)
    nxt = np.roll(P, -1, axis=0)
    mid = (P + nxt) / 2
    ds = np.linalg.norm((nxt - P)[:, 1:3].reshape(len(P), -1), axis=1)
    t = mid[:, 1] - mid[:, 2]
    t /= np.linalg.norm(t, axis=1, keepdims=True)                 # node 2's force: toward node 1
    work = np.sum(t * (nxt[:, 2] - P[:, 2]), 1)                   # per unit F, per segment
    U = 0.5 * (_hinge(P[:, 0], P[:, 1], P[:, 2]) ** 2 + _hinge(P[:, 1], P[:, 2], P[:, 3]) ** 2)
    g = (force_over_b * work - (np.roll(U, -1) - U)) / ds          # generalised force per segment
    s = np.sign(g)
    change = np.nonzero(s != np.roll(s, -1))[0]                   # between segment k and k + 1
    stable = [nxt[k] for k in change if g[k] > 0 > g[(k + 1) % len(g)]]
    q = np.sign(work)
    return Balance(float(force_over_b), int(len(change)), stable, float(work.sum()),
                   int(np.count_nonzero(q != np.roll(q, -1))))


def flat_jacobian(strain: float, force_over_b: float, k_over_b: float, gamma: float = 0.0) -> np.ndarray:
    """Jacobian of the flat follower truss's transverse modes (y_S, y_A), overdamped, in units of
    B / (eta l0^2) [1/s]: ``force_over_b`` = F l0 / B, ``k_over_b`` = k l0^2 / B, ``gamma`` =
    Gamma / (eta l0^2) (0: drag on the nodes only, the SI's Rayleigh function)."""
    f, c = float(force_over_b), float(k_over_b) * float(strain)
    lam = 1.0 - float(strain)                      # the arms' length l / l0 (their differences, F / k, left out)
    M = (np.diag([1.0, 9.0]) / lam ** 2
         + np.array([[-c + f / 2, -1.5 * f], [-0.5 * f, -3.0 * c + 1.5 * f]]) / lam)
    d = 1.0 + gamma * np.array([1.0, 9.0]) / lam ** 2
    return -M / d[:, None]
