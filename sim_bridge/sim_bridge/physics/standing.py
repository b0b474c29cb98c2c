"""A second, independent model of the walker's standing chain: rigid arms in reduced coordinates, its
static equilibria and their linear stability.

Why it exists
-------------
On the free rail at the paper's ko = 8.46 mN m/rad our walker (:class:`ChainEngine`) does not step:
it settles into a static lean (README, Known gaps). This module asks the same physics the question
in another way, so that the lean and the ko at which it loses its stability do not rest on one
implementation's choices (stiff bond springs, their dashpots, the Rosenbrock integrator, the
zero-order hold): the equilibrium is found by a root solve, and its stability from the eigenvalues
of the linearised equations of motion.

How the pieces fit
------------------
* **Coordinates.** q = (X, alpha_1 ... alpha_M): the rail coordinate X of the clamp (the clamped
  nodes move together along x) and the absolute angles of the M arms below the clamp, each of length
  l0 exactly (rigid arms). With ``clamp_anchor`` the clamp bar holds vertex 0 and M = N - 1 arms
  are free, the first hinge measured against the bar; without it vertices 0 and 1 are clamped and
  M = N - 2. The bar points along the tilted rest direction (``params.direction()``).
* **The same physics as the engine** (engine.py's docstring): hinge tension
  T = B dtheta + Gamma dtheta' + tau_motor (torque law of ``torque_law.chain_torques``, continuous in
  time here, without the engine's 10 ms hold); gravity m g_eff on every node; a one-sided penalty
  ground (``contact_stiffness``) with friction mu N tanh(v / v_stick); drag beta on every node; rail
  friction F_s tanh(X' / v_stick). The masses are the engine's: m on each node, the clamped nodes
  (anchor + vertex 0, or vertices 0 and 1) riding on the rail together.
* **Equations.** Lagrange's equations M(q) q'' = sum_j J_j^T (F_j - m a_c,j) - D^T T, with J_j the
  Jacobian of node j, a_c,j its centripetal acceleration and D = d dtheta / d q.
* **Equilibria.** At rest no force has an x component (gravity and the ground's normal force are
  vertical, friction vanishes), so the rail coordinate is neutral and an equilibrium solves the M
  generalised forces on the arm angles, Q_alpha = 0, for the angles (scipy ``fsolve``). The lean the
  engine settles into is one of them (tests compare the two).
* **Stability.** Eigenvalues of the 2(M+1)-dimensional linearisation (central differences). One is 0:
  moving the whole chain along the rail. Friction at a foot at rest linearises to a stiff viscous
  drag mu N / v_stick, which holds the foot in place: a linear perturbation does not slip.
* **Onset.** :func:`stability_scan` follows the equilibrium in ko by continuation from a given shape
  (for instance the engine's lean) and reports the leading eigenvalue; :func:`onset` interpolates where
  its real part crosses zero (a Hopf bifurcation when its imaginary part is not zero).

Scope: a clamped end on a sideways rail along x (``slide_end``, ``slide_direction`` (1, 0)), the
other end free and on the ground, gravity along -y, inertial, no obstacles or bed. Anything else is
refused with the field, its value and why. Not a fixed clamp: there the chain rests with its foot held
by friction that carries a sideways force, which the regularised friction (zero at zero speed) turns
into a slow creep, not an equilibrium (tried: the nearest frictionless equilibrium is a saddle).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

import numpy as np
from scipy.optimize import fsolve

from ..torque_law import chain_torques
from .params import ChainParams, ParameterError

#: Steps of the central differences of the linearisation (positions / angles [m, rad], rates [/s]).
FD_STEP_Q = 1e-7
FD_STEP_V = 1e-8
#: An eigenvalue this small in modulus is the neutral translation along the rail.
NEUTRAL_EIGENVALUE = 1e-6
#: fsolve's residual [N m] above which an equilibrium counts as not found.
EQUILIBRIUM_RESIDUAL = 1e-9


def _refuse(field_name: str, value, why: str):
    raise ParameterError(f'{field_name} = {value!r} is not supported by the standing-chain model: {why}')


@dataclass
class ScanRow:
    """One ko of a stability scan."""
    ko: float                       # [N m/rad]
    dtheta: np.ndarray              # equilibrium hinge angles per vertex [rad] (0 without a hinge)
    leading: complex                # eigenvalue with the largest real part, translation left out [1/s]
    converged: bool


class StandingChain:
    """Rigid-arm model of a chain clamped to a sideways rail at one end and standing on the ground."""

    def __init__(self, params: ChainParams, enabled: Optional[Sequence[bool]] = None):
        """``enabled``: per vertex, False for a motor that is off (the scenario's disabled_vertices)."""
        p = params.validate()
        if p.left_end != 'clamped' or p.right_end != 'free':
            _refuse('left_end/right_end', (p.left_end, p.right_end), "needs ('clamped', 'free')")
        if p.slide_end != 'left':
            _refuse('slide_end', p.slide_end, "needs 'left' (the clamp on a rail)")
        sd = np.asarray(p.slide_direction, float)
        if abs(sd[1]) > 1e-12 or sd[0] == 0:
            _refuse('slide_direction', p.slide_direction, 'needs a rail along x, (1, 0)')
        gd = np.asarray(p.gravity_direction, float)
        if abs(gd[0]) > 1e-12 or gd[1] >= 0:
            _refuse('gravity_direction', p.gravity_direction, 'needs gravity along -y')
        if not p.ground or not p.ground_strain:
            _refuse('ground/ground_strain', (p.ground, p.ground_strain), 'needs a chain standing on the ground')
        if p.mass <= 0:
            _refuse('mass', p.mass, 'needs an inertial chain, mass > 0')
        if p.obstacles or p.bed_beads:
            _refuse('obstacles/bed_beads', (p.obstacles, p.bed_beads), 'has neither obstacles nor a bed')
        if p.follower_force:
            _refuse('follower_force', p.follower_force, 'models odd torques only')
        if p.theta0 != math.pi:
            _refuse('theta0', p.theta0, 'needs straight rest angles, theta0 = pi')
        if enabled is not None and len(enabled) != p.n_vertices:
            _refuse('enabled', list(enabled), f'needs one value per vertex ({p.n_vertices})')
        self.enabled = None if enabled is None else [bool(e) for e in enabled]
        self.p = p
        N, l0 = p.n_vertices, p.arm_length
        self.first_free = 0 if p.clamp_anchor else 1          # last clamped vertex
        self.n_arms = N - 1 - self.first_free
        d = p.direction()
        self.alpha_bar = math.atan2(d[1], d[0])              # the clamp's rest direction
        y0 = float(p.origin[1])
        # The clamped vertex's height and the ground line (engine: the foot of the chain pushed in by dl).
        self.y_clamp = y0 + self.first_free * l0 * d[1]
        self.ground_y = y0 + ((N - 1) * l0 - p.ground_compression()) * d[1]
        # Hinges in this model: vertex first_free .. N-2 (the foot has none; vertex 0 has one only with
        # the anchor). dtheta_i = alpha_{i+1-first_free} - alpha_{i-first_free}, alpha_0 = the bar.
        self.hinge_vertices = np.arange(self.first_free, N - 1)
        self.B = np.array(p.per_vertex('hinge_stiffness'))[self.hinge_vertices]
        self.Gam = np.array(p.per_vertex('hinge_damping'))[self.hinge_vertices]
        self.has_hinge = [False] * N
        for i in self.hinge_vertices:
            self.has_hinge[i] = True
        self.m_node = p.mass
        self.m_rail = 2 * p.mass                               # the two clamped nodes
        self.ko = p.ko
        nq = self.n_arms + 1
        Dm = np.zeros((self.n_arms, nq))                       # d dtheta / d q
        for h in range(self.n_arms):
            Dm[h, h + 1] = 1.0
            if h > 0:
                Dm[h, h] = -1.0
        self.Dm = Dm

    # ------------------------------------------------------------------ geometry
    def dtheta_of(self, alpha: np.ndarray) -> np.ndarray:
        """Hinge angles per vertex [rad] for arm angles ``alpha`` (0 where a vertex has no hinge)."""
        d = np.diff(np.concatenate([[self.alpha_bar], alpha]))
        d = (d + math.pi) % (2 * math.pi) - math.pi
        out = np.zeros(self.p.n_vertices)
        out[self.hinge_vertices] = d
        return out

    def alpha_of(self, dtheta: Sequence[float]) -> np.ndarray:
        """Arm angles for hinge angles per vertex (the inverse of :meth:`dtheta_of`)."""
        d = np.asarray(dtheta, float)[self.hinge_vertices]
        return self.alpha_bar + np.cumsum(d)

    def node_positions(self, X: float, alpha: np.ndarray) -> np.ndarray:
        """Positions [m] of vertex first_free .. N-1 (the clamped vertex first)."""
        e = np.stack([np.cos(alpha), np.sin(alpha)], 1) * self.p.arm_length
        return np.vstack([[X, self.y_clamp], np.array([X, self.y_clamp]) + np.cumsum(e, 0)])

    # ------------------------------------------------------------------ dynamics
    def _generalised(self, q: np.ndarray, qd: np.ndarray, ko: float):
        """Mass matrix M(q) and generalised force Q(q, q') (centripetal terms included)."""
        p, l0 = self.p, self.p.arm_length
        alpha, ald = q[1:], qd[1:]
        nq = len(q)
        e = np.stack([np.cos(alpha), np.sin(alpha)], 1)
        ep = np.stack([-np.sin(alpha), np.cos(alpha)], 1)
        dth = self.dtheta_of(alpha)
        tau, _ = chain_torques(list(dth), self.has_hinge, ko, p.tau_max, p.digital_stiffness, self.enabled)
        dd = self.Dm @ qd
        T = self.B * dth[self.hinge_vertices] + self.Gam * dd + np.asarray(tau)[self.hinge_vertices]
        Q = -self.Dm.T @ T
        M = np.zeros((nq, nq))
        M[0, 0] = self.m_rail
        Q[0] -= p.slide_friction * math.tanh(qd[0] / p.stick_velocity) if p.slide_friction else 0.0
        Q[0] -= p.substrate_friction * 2 * qd[0]               # drag on the two clamped nodes
        pos = np.array([q[0], self.y_clamp])
        J = np.zeros((2, nq))
        J[0, 0] = 1.0
        a_c = np.zeros(2)
        for j in range(self.n_arms):
            pos = pos + l0 * e[j]
            J = J.copy()
            J[:, j + 1] = l0 * ep[j]
            a_c = a_c - l0 * ald[j] ** 2 * e[j]
            v = J @ qd
            F = np.array([0.0, -self.m_node * p.gravity]) - p.substrate_friction * v
            pen = self.ground_y - pos[1]
            if pen > 0:
                n_force = p.contact_stiffness * pen
                F[1] += n_force
                F[0] -= p.friction_coefficient * n_force * math.tanh(v[0] / p.stick_velocity)
            M += self.m_node * J.T @ J
            Q += J.T @ (F - self.m_node * a_c)
        return M, Q

    def rhs(self, state: np.ndarray, ko: Optional[float] = None) -> np.ndarray:
        """d/dt of state = (q, q'), q = (X, alpha_1 ... alpha_M)."""
        nq = self.n_arms + 1
        q, qd = state[:nq], state[nq:]
        M, Q = self._generalised(q, qd, self.ko if ko is None else ko)
        return np.concatenate([qd, np.linalg.solve(M, Q)])

    def energy(self, state: np.ndarray) -> float:
        """Kinetic + hinge + gravity + ground penalty energy [J] (conserved without damping, friction
        and motors: tests check the equations of motion with it)."""
        p = self.p
        nq = self.n_arms + 1
        q, qd = state[:nq], state[nq:]
        M, _ = self._generalised(q, qd, 0.0)
        X = self.node_positions(q[0], q[1:])[1:]
        dth = self.dtheta_of(q[1:])[self.hinge_vertices]
        pen = np.clip(self.ground_y - X[:, 1], 0.0, None)
        return float(0.5 * qd @ M @ qd + 0.5 * np.sum(self.B * dth ** 2)
                     + self.m_node * p.gravity * np.sum(X[:, 1]) + 0.5 * p.contact_stiffness * np.sum(pen ** 2))

    # ------------------------------------------------------------------ equilibria and stability
    def equilibrium(self, guess_dtheta: Sequence[float], ko: Optional[float] = None):
        """(dtheta per vertex [rad], residual [N m]) of the equilibrium found from ``guess_dtheta``."""
        ko = self.ko if ko is None else ko
        zero = np.zeros(self.n_arms + 1)

        def forces(alpha):
            return self._generalised(np.concatenate([[0.0], alpha]), zero, ko)[1][1:]
        with warnings.catch_warnings():        # a poor start: judged by the residual below
            warnings.simplefilter('ignore', RuntimeWarning)
            alpha = fsolve(forces, self.alpha_of(guess_dtheta), xtol=1e-13)
        return self.dtheta_of(alpha), float(np.abs(forces(alpha)).max())

    def jacobian(self, dtheta: Sequence[float], ko: Optional[float] = None) -> np.ndarray:
        """Linearisation of :meth:`rhs` about the state at rest with hinge angles ``dtheta``."""
        nq = self.n_arms + 1
        s0 = np.concatenate([[0.0], self.alpha_of(dtheta), np.zeros(nq)])
        A = np.zeros((2 * nq, 2 * nq))
        for i in range(2 * nq):
            h = FD_STEP_Q if i < nq else FD_STEP_V
            s1, s2 = s0.copy(), s0.copy()
            s1[i] += h
            s2[i] -= h
            A[:, i] = (self.rhs(s1, ko) - self.rhs(s2, ko)) / (2 * h)
        return A

    def eigenvalues(self, dtheta: Sequence[float], ko: Optional[float] = None) -> np.ndarray:
        """Eigenvalues [1/s] about an equilibrium, largest real part first, the neutral translation
        along the rail left out."""
        w = np.linalg.eigvals(self.jacobian(dtheta, ko))
        w = w[np.abs(w) > NEUTRAL_EIGENVALUE]
        return w[np.argsort(-w.real, kind='stable')]


def stability_scan(params: ChainParams, ko_values: Iterable[float], guess_dtheta: Sequence[float],
                   enabled: Optional[Sequence[bool]] = None) -> list[ScanRow]:
    """Follow an equilibrium through ``ko_values`` (in the given order, each solve starting from the
    last shape) and report its leading eigenvalue."""
    model = StandingChain(params, enabled)
    rows, guess = [], np.asarray(guess_dtheta, float)
    for ko in ko_values:
        dth, res = model.equilibrium(guess, ko)
        ok = res < EQUILIBRIUM_RESIDUAL
        lead = complex(model.eigenvalues(dth, ko)[0]) if ok else complex('nan')
        rows.append(ScanRow(float(ko), dth, lead, ok))
        if ok:
            guess = dth
    return rows


def onset(rows: Sequence[ScanRow]) -> Optional[tuple[float, float]]:
    """(ko [N m/rad], |Im lambda| [1/s]) where the leading real part first turns positive in a scan
    (linear interpolation), or None if it never does. Rows must be in increasing ko."""
    for a, b in zip(rows, rows[1:]):
        if a.converged and b.converged and a.leading.real < 0 <= b.leading.real:
            f = -a.leading.real / (b.leading.real - a.leading.real)
            return a.ko + f * (b.ko - a.ko), abs(a.leading.imag + f * (b.leading.imag - a.leading.imag))
    return None
