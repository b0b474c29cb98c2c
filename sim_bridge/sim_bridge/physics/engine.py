"""The discrete odd chain (paper SI Sec. "Discrete simulations", eq. DiscreteEOM), in SI units.

How the pieces fit
------------------
* **Nodes and vertices.** The engine integrates *nodes* in the table plane joined by stiff bonds
  (stiffness k, rest length l0). The robot's *vertices* are nodes; a clamped end with
  ``clamp_anchor`` adds one fixed *anchor* node beyond the end vertex (the clamp bar), so that the
  end vertex keeps a hinge angle measured against the clamp (the von Mises truss of Methods Sec. 2:
  theta_L is the angle between the support and the first bar). Hinges live on interior nodes.
* **Angles.** theta_a is the counter-clockwise angle from bond (a -> a-1) to bond (a -> a+1); flat = pi
  (SI: theta = Im Log(z_{a,a+1}/z_{a,a-1}), taken in (0, 2 pi)). dtheta_a = theta_a - theta0.
* **Forces** (virtual work, F = -sum_a tau_a grad theta_a - grad E_bonds): angular tension
  tau_a = B_a dtheta_a + Gamma_a dtheta_dot_a + tau_motor_a. The Gamma term is assembled as the
  damping matrix G^T Gamma G (G = d theta / d x), so that the overdamped limit reads
  (beta I + G^T Gamma G) x' = F_rest (DESIGN.md); plus gravity m g_eff, ground contact (one-sided
  penalty normal force, friction mu N tanh(v/v_stick)), circular obstacles and the friction of a
  sliding clamp on its rail (``slide_friction`` F_s: -F_s tanh(u/v_stick) on the rail coordinate u;
  inertial runs).
* **Constraints.** Positions are x = P q + c: free nodes own two generalised coordinates, fixed nodes
  none (their position c is prescribed: clamps, compression), and a rigid group of fixed nodes
  (a brace, or a clamp on a rail) shares translation coordinates along given directions.
* **Integrator.** Linearly implicit Rosenbrock method ROS4 (Shampine 1982: order 4, embedded
  order 3, A-stable, R(inf) = 1/3) with step-size control. It needs the exact Jacobian, which
  ``_rhs`` assembles analytically: bond and hinge stiffness (Gauss-Newton plus geometric terms),
  the damping Jacobian of the hinge dampers and of the turning arm dashpots, ground friction
  (tests compare it with finite differences). Stiff bonds (k l0^2/B up to 1e4) need no microscopic
  steps: ~1-2 steps per 10 ms tick. Motor torques are held constant over a control period
  (zero-order hold); in ``continuous`` mode the torque law is evaluated inside the right-hand
  side (the paper's model, for validation).
* **Two implementations.** This file is the readable numpy reference. ``kernels.py`` computes the
  same model compiled with numba (``backend='numba'``, the default where it applies: zero-order
  hold and clamps / braces / slides), ~20x faster per tick; tests check that both agree.
* **Dynamics.** mass > 0: m x'' = F - (beta I + G^T Gamma G) x'. mass = 0: overdamped. With
  beta = 0 the overdamped matrix is singular whenever a bond can stretch without changing an
  angle (a free chain); the engine then stops with a clear error instead of producing garbage.

Friction on the ground in the overdamped limit uses the previous step's velocity to form an
effective drag mu N tanh(|v|/v_stick)/|v| (semi-implicit, documented limitation).
"""
from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.linalg import LinAlgError, LinAlgWarning, lu_factor, lu_solve

from .params import ChainParams

#: Shampine's ROS4 parameter set (Shampine 1982; Hairer & Wanner, Solving ODEs II, Sec. IV.7):
#: order 4 with an embedded order-3 solution, A-stable with R(inf) = 1/3. Stages solve
#: (I/(gamma h) - J) g_i = f(y + sum a_ij g_j) + sum c_ij g_j / h; the 4th stage reuses the 3rd f.
ROS4_GAMMA = 0.5
ROS4 = (2.0, 48 / 25, 6 / 25, -8.0, 372 / 25, 12 / 5, -112 / 125, -54 / 125, -2 / 5,
        19 / 9, 1 / 2, 25 / 108, 125 / 108, 17 / 54, 7 / 36, 0.0, 125 / 108)


class SimulationDiverged(RuntimeError):
    """The state became non-finite (or the step size collapsed); says when and where."""

    def __init__(self, time: float, vertex: int, reason: str):
        super().__init__(f'simulation diverged at t = {time:.6g} s, vertex {vertex}: {reason}')
        self.time = time
        self.vertex = vertex


class SingularDynamics(RuntimeError):
    """Overdamped dynamics with a singular friction/damping matrix."""


def _perp(b: np.ndarray) -> np.ndarray:
    return np.stack((-b[:, 1], b[:, 0]), axis=1)


@dataclass
class StepStats:
    steps: int = 0
    rejected: int = 0
    rhs_evals: int = 0
    jac_evals: int = 0


class ChainEngine:
    """The chain's state and dynamics. Units: SI throughout.

    Typical use (local transport, zero-order hold)::

        eng = ChainEngine(params)
        for tick in range(n):
            torques = controller(eng.dtheta())
            eng.step(torques)
    """

    def __init__(self, params: ChainParams, motor_law: Optional[Callable[[np.ndarray], np.ndarray]] = None,
                 backend: Optional[str] = None):
        self.p = params.validate()
        self._law = motor_law
        N = params.n_vertices
        l0 = params.arm_length
        self.anchor_left = params.left_end == 'clamped' and params.clamp_anchor
        self.anchor_right = params.right_end == 'clamped' and params.clamp_anchor
        off = 1 if self.anchor_left else 0
        self.n_nodes = n = N + off + (1 if self.anchor_right else 0)
        self.vertex_node = np.arange(N) + off
        self.hinge_nodes = np.arange(1, n - 1)
        node_has_hinge = np.zeros(n, bool)
        node_has_hinge[1:n - 1] = True
        self.has_hinge = node_has_hinge[self.vertex_node]           # per vertex
        # Per-hinge material (anchor nodes carry no hinge; anchor-side vertices use their own value).
        b_v = np.array(params.per_vertex('hinge_stiffness'))
        g_v = np.array(params.per_vertex('hinge_damping'))
        b_node = np.zeros(n)
        g_node = np.zeros(n)
        b_node[self.vertex_node] = b_v
        g_node[self.vertex_node] = g_v
        self.B = b_node[1:n - 1]
        self.Gam = g_node[1:n - 1]
        self.k = params.k_bond
        self.l0 = l0
        self.beta = params.substrate_friction
        self.c_bond = params.bond_damping_value
        self.inertial = params.mass > 0
        self.m_node = np.full(n, params.mass)
        self.theta0 = params.theta0
        self.stats = StepStats()

        # ------------------------------------------------------------ fixed nodes and groups
        fixed = np.zeros(n, bool)
        left_fixed, right_fixed = [], []
        if params.left_end in ('pinned', 'clamped'):
            left_fixed = [0] if params.left_end == 'pinned' else [0, 1]
        if params.right_end in ('pinned', 'clamped'):
            right_fixed = [n - 1] if params.right_end == 'pinned' else [n - 2, n - 1]
        fixed[left_fixed + right_fixed] = True
        self.fixed = fixed
        self._left_fixed, self._right_fixed = left_fixed, right_fixed
        if params.brace and params.slide_end:
            raise ValueError('brace and slide_end cannot be combined')
        groups: list[tuple[list[int], list[np.ndarray]]] = []
        if params.brace and fixed.any():
            groups.append((left_fixed + right_fixed, [np.array([1.0, 0.0]), np.array([0.0, 1.0])]))
        if params.slide_end:
            d = np.asarray(params.slide_direction, float)
            groups.append((left_fixed if params.slide_end == 'left' else right_fixed, [d / np.linalg.norm(d)]))
        cols = []
        for i in np.flatnonzero(~fixed):
            for c in (0, 1):
                e = np.zeros(2 * n)
                e[2 * i + c] = 1.0
                cols.append(e)
        self._n_free_cols = len(cols)
        for nodes, dirs in groups:
            for d in dirs:
                e = np.zeros(2 * n)
                for i in nodes:
                    e[2 * i:2 * i + 2] = d
                cols.append(e)
        self.P = np.array(cols).T if cols else np.zeros((2 * n, 0))
        self.nq = self.P.shape[1]
        # The sliding clamp's coordinate (its translation along the rail), for rail friction.
        self._slide_col = len(cols) - 1 if params.slide_end else -1
        self.free_nodes = np.flatnonzero(~fixed)

        # ------------------------------------------------------------ initial configuration
        self._dir = np.array(params.direction())
        self._nrm = np.array([-self._dir[1], self._dir[0]]) * (1.0 if params.buckle_sign >= 0 else -1.0)
        self._origin = np.asarray(params.origin, float) - off * l0 * self._dir
        X = self._initial_shape(params.compression())
        # The ground line: given, or through the foot of a standing chain (ground_strain).
        self.ground_y = float(X[self._foot_node(), 1]) if params.ground_strain else params.ground_y
        # Lowering a standing chain onto the ground (ground_ramp): the fixed end starts dl higher
        # along the chain, straight, and comes down at a constant rate (see _lower).
        self._lower_shift = np.zeros(2)
        if params.ground_strain and params.ground_ramp > 0:
            self._lower_shift = params.ground_compression() * np.array(params.foot_direction())
            X = self._origin + np.arange(n)[:, None] * l0 * self._dir - self._lower_shift
        self.c = np.zeros(2 * n)
        self.c[np.repeat(fixed, 2)] = X.reshape(-1)[np.repeat(fixed, 2)]
        # Lowering the fixed end (ground_ramp, or lower_by over lower_time): from where it starts now.
        self._c_start = self.c.copy()
        self._lower_time = params.ground_ramp
        if params.lower_by:
            self._lower_shift = params.lower_by * np.array(params.foot_direction())
            self._lower_time = params.lower_time
        self.q = np.zeros(self.nq)
        self.q[:self._n_free_cols] = X[self.free_nodes].reshape(-1)
        self.project_to_arms()
        self.u = np.zeros(self.nq)
        self.t = 0.0
        self.tick = 0
        self.motor = np.zeros(N)                 # per-vertex motor torque (ZOH) [N m]
        self._h = params.control_period / 4
        self._v_lag = np.zeros(2 * n)            # last velocity, for overdamped ground friction
        self.mass_q = self.P.T @ (np.repeat(self.m_node, 2)[:, None] * self.P) if self.inertial else None
        self._err_scale = self._compute_scale()
        self.f_ext = np.zeros(2 * n)             # external force per node, held over a tick (granular bed) [N]
        self.bed = self._make_bed()
        self.backend = self._choose_backend(backend)

    # ---------------------------------------------------------------- compiled fast path
    def _choose_backend(self, backend: Optional[str]) -> str:
        """'numba' (compiled kernels.py) where it applies, else 'numpy' (this file, the reference).

        ``backend`` or the environment variable ODDCHAIN_PHYSICS_BACKEND: auto | numba | numpy.
        The compiled path needs zero-order-hold torques (no motor_law) and a P with at most one
        non-zero per row; 'auto' falls back to numpy otherwise.
        """
        want = backend or os.environ.get('ODDCHAIN_PHYSICS_BACKEND', 'auto')
        if want not in ('auto', 'numba', 'numpy'):
            raise ValueError(f"backend = {want!r} is not allowed: 'auto', 'numba' or 'numpy'")
        if want == 'numpy':
            return 'numpy'
        nnz = np.count_nonzero(self.P, axis=1)
        rows_ok = bool(np.all(nnz <= 1)) and self.nq > 0
        if self._law is not None or not rows_ok or self.p.follower_force:
            if want == 'numba':
                raise ValueError('backend = numba is not allowed here: it needs zero-order-hold torques '
                                 '(no continuous motor law), no follower forces, and clamps, braces or '
                                 'slides only')
            return 'numpy'
        try:
            from . import kernels
        except ImportError:
            if want == 'numba':
                raise
            return 'numpy'
        self._kernels = kernels
        P = self.P
        self._k_col = np.where(nnz > 0, np.argmax(P != 0, axis=1), -1).astype(np.int64)
        self._k_coef = np.array([P[r, c] if c >= 0 else 0.0 for r, c in enumerate(self._k_col)])
        pr = self.p
        g = np.zeros(2)
        if pr.gravity > 0 and pr.mass > 0:
            gd = np.asarray(pr.gravity_direction, float)
            g = pr.mass * pr.gravity * gd / np.linalg.norm(gd)
        fp = np.zeros(15)
        fp[[kernels.K_BOND, kernels.L0, kernels.C_BOND, kernels.BETA, kernels.OFFS]] = (
            self.k, self.l0, self.c_bond, self.beta, math.pi - self.theta0)
        fp[kernels.GFX], fp[kernels.GFY] = g
        fp[[kernels.GROUND, kernels.GROUND_Y, kernels.KC, kernels.MU, kernels.VS, kernels.INERTIAL]] = (
            1.0 if pr.ground else 0.0, self.ground_y, pr.contact_stiffness, pr.friction_coefficient,
            pr.stick_velocity, 1.0 if self.inertial else 0.0)
        fp[kernels.RAIL_F], fp[kernels.RAIL_COL] = pr.slide_friction, max(self._slide_col, 0)
        self._k_fp = fp
        self._k_obst = np.array(pr.obstacles, float).reshape(-1, 3)
        self._k_motor = np.zeros(self.n_nodes)
        self._k_minv = 1.0 / np.diag(self.mass_q) if self.inertial else np.ones(self.nq)
        # Load (or, without a cache, compile: ~10 s) the kernels now, not in the first control tick.
        # A zero duration runs no step; tools/bootstrap.py fills numba's cache at set-up.
        kernels.advance(self._y(), 1e-3, 0.0, self._k_motor, self.B, self.Gam, fp, self._k_obst, self.f_ext, self._k_col,
                        self._k_coef, self.c, self._k_minv, self._v_lag, self._err_scale)
        kernels.node_dtheta(self.q, self._k_col, self._k_coef, self.c, 0.0)
        return 'numba'

    def _advance_compiled(self, y: np.ndarray, duration: float) -> np.ndarray:
        motor_node = self._k_motor
        motor_node[self.vertex_node] = self.motor
        y_new, elapsed, h, steps, rejected, status = self._kernels.advance(
            y, min(self._h, duration), duration, motor_node, self.B, self.Gam, self._k_fp, self._k_obst,
            self.f_ext, self._k_col, self._k_coef, self.c, self._k_minv, self._v_lag, self._err_scale)
        self.stats.steps += steps
        self.stats.rejected += rejected
        self.stats.jac_evals += steps + rejected
        self.stats.rhs_evals += 3 * (steps + rejected)
        self._h = h
        if status == 1:
            raise SingularDynamics('overdamped dynamics are singular for this chain (a bond can stretch '
                                   'without changing an angle): set substrate_friction > 0 or mass > 0')
        if status:
            self.t += elapsed
            self._set_y(y_new)
            why = 'singular step matrix' if status == 2 else \
                'step size collapsed (state became non-finite or the dynamics are too stiff)'
            raise SimulationDiverged(self.t, self._worst_vertex(y_new), why)
        return y_new

    def _make_bed(self):
        """The granular bed (digger), settled under gravity before the run, or None."""
        pr = self.p
        if not pr.bed_beads:
            return None
        from .granular import GranularBed
        gd = np.asarray(pr.gravity_direction, float)
        g = pr.gravity * gd / np.linalg.norm(gd)
        bed = GranularBed(beads=pr.bed_beads, radius=pr.bead_radius, mass=pr.bead_mass, stiffness=pr.bead_stiffness,
                          drag=pr.bead_drag, width=pr.bed_width, centre_x=self.node_positions()[self.fixed][:, 0].mean()
                          if self.fixed.any() else float(pr.origin[0]), ground_y=self.ground_y, gravity=tuple(g),
                          chain_radius=pr.chain_radius, substeps=pr.bed_substeps, seed=pr.bed_seed,
                          friction=pr.bead_friction)
        bed.settle(pr.bed_settle, np.array([bed.xmin - 1.0, self.ground_y + 10.0]), pr.control_period)
        return bed

    # ---------------------------------------------------------------- geometry helpers
    def _foot_node(self) -> int:
        """The free end's node of a chain with one free end (the foot of a standing chain)."""
        return self.n_nodes - 1 if self.p.right_end == 'free' else 0

    def _initial_shape(self, dl: float) -> np.ndarray:
        """Straight chain, or a buckled first mode whose arc length matches the arms when compressed.

        A standing chain (ground_strain) is buckled the same way between its fixed end and its foot,
        which sits on the ground pushed in by dl along the chain.
        """
        n, l0 = self.n_nodes, self.l0
        s = np.arange(n) * l0
        y = np.zeros(n)
        lf, rf = self._left_fixed, self._right_fixed
        ends = (self.p.left_end, self.p.right_end)
        if self.p.ground_strain:          # the foot moves toward the fixed end by dl
            dl = self.p.ground_compression()
            foot_right = self.p.right_end == 'free'
            i0, i1 = (max(lf), n - 1) if foot_right else (0, min(rf))
            fixed_end = ends[0] if foot_right else ends[1]
            ends = (fixed_end, fixed_end)
            moved, shift = ([n - 1], -dl) if foot_right else ([0], dl)
        elif dl != 0:                     # the right clamp moves toward the left one by dl
            i0, i1, moved, shift = max(lf), min(rf), rf, -dl
        if dl != 0:
            s = s.copy()
            s[moved] += shift
            span = s[i1] - s[i0]
            idx = np.arange(i0, i1 + 1)
            u = (idx - i0) / (i1 - i0)
            clamped = ends == ('clamped', 'clamped')
            mode = (1 - np.cos(2 * np.pi * u)) / 2 if clamped else np.sin(np.pi * u)
            target = (i1 - i0) * l0
            xs = s[i0] + u * span

            def arc(a: float) -> float:
                return float(np.sum(np.hypot(np.diff(xs), np.diff(a * mode))))

            lo, hi = 0.0, target
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if arc(mid) < target else (lo, mid)
            s[idx] = xs
            y[idx] = 0.5 * (lo + hi) * mode
        return self._origin + s[:, None] * self._dir + y[:, None] * self._nrm

    def x_flat(self, q: Optional[np.ndarray] = None) -> np.ndarray:
        return self.P @ (self.q if q is None else q) + self.c

    def node_positions(self) -> np.ndarray:
        return self.x_flat().reshape(-1, 2)

    def positions(self) -> np.ndarray:
        """Vertex positions (N, 2) [m]."""
        return self.node_positions()[self.vertex_node]

    def node_velocities(self) -> np.ndarray:
        """Node velocities (n_nodes, 2) [m/s]."""
        v = (self.P @ self.u) if self.inertial else self._v_lag
        return v.reshape(-1, 2)

    def velocities(self) -> np.ndarray:
        """Vertex velocities (N, 2) [m/s]."""
        return self.node_velocities()[self.vertex_node]

    @staticmethod
    def _bonds(X: np.ndarray):
        b = X[1:] - X[:-1]
        L2 = np.einsum('ij,ij->i', b, b)
        return b, L2

    def _node_dtheta(self, b: np.ndarray) -> np.ndarray:
        cross = b[:-1, 0] * b[1:, 1] - b[:-1, 1] * b[1:, 0]
        dot = np.einsum('ij,ij->i', b[:-1], b[1:])
        return np.arctan2(cross, dot) + (math.pi - self.theta0)

    def _all_dtheta(self) -> np.ndarray:
        """theta - theta0 at every node (0 at the two chain ends)."""
        if self.backend == 'numba':
            return self._kernels.node_dtheta(self.q, self._k_col, self._k_coef, self.c, self._k_fp[self._kernels.OFFS])
        b, _ = self._bonds(self.node_positions())
        d = np.zeros(self.n_nodes)
        d[1:-1] = self._node_dtheta(b)
        return d

    def angles(self) -> np.ndarray:
        """Vertex hinge angles theta [rad] (flat = pi; pi where a vertex has no hinge)."""
        theta = self._all_dtheta() + self.theta0
        theta[0] = theta[-1] = math.pi
        return theta[self.vertex_node]

    def dtheta(self) -> np.ndarray:
        """theta - theta0 per vertex [rad] (0 where a vertex has no hinge)."""
        return self._all_dtheta()[self.vertex_node]

    # ---------------------------------------------------------------- forces and Jacobians
    def _grad_phi(self, b, L2):
        """Phi = d phi_j / d x (bond angles), dense (nb, 2n), and p_j = perp(b_j)/L_j^2."""
        n = self.n_nodes
        p = _perp(b) / L2[:, None]
        nb = n - 1
        Phi = np.zeros((nb, n, 2))
        j = np.arange(nb)
        Phi[j, j] = -p
        Phi[j, j + 1] = p
        return Phi.reshape(nb, 2 * n), p

    def _assemble(self, x: np.ndarray, v: Optional[np.ndarray], want_jac: bool):
        """Forces f(x) [N], damping matrix D(x) and (optionally) stiffness K = -df/dx, dfriction/dv."""
        n = self.n_nodes
        X = x.reshape(n, 2)
        b, L2 = self._bonds(X)
        L = np.sqrt(L2)
        Phi, p = self._grad_phi(b, L2)
        G = Phi[1:] - Phi[:-1]                  # d theta_hinge / d x, (nh, 2n)
        dth = self._node_dtheta(b)
        motor_node = np.zeros(n)
        dtau = None
        if self._law is not None:
            d_v = np.zeros(n)
            d_v[1:-1] = dth
            tau_v, dtau = self._law(d_v[self.vertex_node])
            motor_node[self.vertex_node] = tau_v
        else:
            motor_node[self.vertex_node] = self.motor
        T = np.zeros(n)
        T[1:-1] = self.B * dth + motor_node[1:-1]
        U = T[:-1] - T[1:]
        F = np.zeros((n, 2))
        up = U[:, None] * p
        F[:-1] += up
        F[1:] -= up
        ext = (L - self.l0)[:, None] * b / L[:, None] * self.k
        F[:-1] += ext
        F[1:] -= ext
        pr = self.p
        if pr.gravity > 0 and pr.mass > 0:
            gd = np.asarray(pr.gravity_direction, float)
            F += pr.mass * pr.gravity * gd / np.linalg.norm(gd)
        bh = b / L[:, None]
        outer = bh[:, :, None] * bh[:, None, :]
        D = (G.T * self.Gam) @ G + self._assemble_blocks(self.c_bond * outer, n)
        if self.beta > 0:
            D[np.diag_indices(2 * n)] += self.beta
        kc_diag = np.zeros(2 * n)
        fric_dv = np.zeros(2 * n)
        if pr.ground:
            pen = self.ground_y - X[:, 1]
            touch = pen > 0
            if touch.any():
                N_ = pr.contact_stiffness * pen[touch]
                F[touch, 1] += N_
                kc_diag[2 * np.flatnonzero(touch) + 1] += pr.contact_stiffness
                vs = pr.stick_velocity
                mu = pr.friction_coefficient
                vx = (v if v is not None else self._v_lag)[2 * np.flatnonzero(touch)]
                if self.inertial:
                    th = np.tanh(vx / vs)
                    F[touch, 0] -= mu * N_ * th
                    fric_dv[2 * np.flatnonzero(touch)] = mu * N_ / vs * (1 - th ** 2)
                else:   # effective drag from the previous velocity (semi-implicit)
                    speed = np.abs(vx)
                    c = np.where(speed > 1e-12, mu * N_ * np.tanh(speed / vs) / np.maximum(speed, 1e-12),
                                 mu * N_ / vs)
                    D[2 * np.flatnonzero(touch), 2 * np.flatnonzero(touch)] += c
        for (ox, oy, r) in pr.obstacles:
            d = X - np.array([ox, oy])
            dist = np.hypot(d[:, 0], d[:, 1])
            inside = dist < r
            if inside.any():
                nvec = d[inside] / np.maximum(dist[inside], 1e-12)[:, None]
                F[inside] += pr.contact_stiffness * (r - dist[inside])[:, None] * nvec
                idx = np.flatnonzero(inside)
                for c in (0, 1):
                    kc_diag[2 * idx + c] += pr.contact_stiffness
        F += self.f_ext.reshape(n, 2)
        fa = pr.follower_force
        if fa:      # on node i, along its bond toward node i - 1: F_i = -fa b_{i-1} / |b_{i-1}|
            F[1:] -= fa * b / L[:, None]
        f = F.reshape(-1)
        if not want_jac:
            return f, D, None, None
        # Stiffness: per-bond 2x2 blocks (bond Hessian + tension x Hessian of the bond angle),
        # plus G^T C G with C = dT/d theta (hinge B and, in continuous mode, the torque law).
        H = self._phi_hessians(b, L2)
        self._geom = (b, G, n, H)
        Q = self.k * (outer + (1 - self.l0 / L)[:, None, None] * (np.eye(2) - outer)) + U[:, None, None] * H
        K = self._assemble_blocks(Q, n)
        C = np.diag(self.B)
        if dtau is not None:        # continuous mode: d tau_motor / d dtheta of the torque law
            c_node = np.zeros((n, n))
            c_node[np.ix_(self.vertex_node, self.vertex_node)] = dtau
            C = C + c_node[1:-1, 1:-1]
        K += G.T @ C @ G
        K[np.diag_indices(2 * n)] += kc_diag
        if fa:      # K = -dF/dx of the follower forces (not symmetric: the forces are not conservative)
            proj = fa * (np.eye(2) - outer) / L[:, None, None]
            for j in range(n - 1):
                K[2 * j + 2:2 * j + 4, 2 * j + 2:2 * j + 4] += proj[j]
                K[2 * j + 2:2 * j + 4, 2 * j:2 * j + 2] -= proj[j]
        return f, D, K, fric_dv

    @staticmethod
    def _phi_hessians(b: np.ndarray, L2: np.ndarray) -> np.ndarray:
        """Hessians of the bond angles phi_j w.r.t. the bond vectors b_j, (nb, 2, 2)."""
        bx, by = b[:, 0], b[:, 1]
        L4 = L2 * L2
        H = np.empty((len(b), 2, 2))
        H[:, 0, 0] = 2 * bx * by / L4
        H[:, 1, 1] = -H[:, 0, 0]
        H[:, 0, 1] = H[:, 1, 0] = (by * by - bx * bx) / L4
        return H

    @staticmethod
    def _assemble_blocks(Q: np.ndarray, n: int) -> np.ndarray:
        """Node matrix sum_j [[Q_j, -Q_j], [-Q_j, Q_j]] over bonds (x_j, x_{j+1})."""
        K4 = np.zeros((n, 2, n, 2))
        j = np.arange(n - 1)
        K4[j, :, j, :] += Q
        K4[j + 1, :, j + 1, :] += Q
        K4[j, :, j + 1, :] -= Q
        K4[j + 1, :, j, :] -= Q
        return K4.reshape(2 * n, 2 * n)

    def _damping_jacobian(self, xdot: np.ndarray) -> np.ndarray:
        """d(D(x) xdot)/dx at fixed xdot, D = G^T Gamma G (uses the last _assemble's geometry).

        With a tiny beta the damping matrix is nearly singular along the bonds, so this term (which
        a plain W-method would drop) is what keeps the steps large during fast snapping.
        """
        b, G, n, H = self._geom
        xd = xdot.reshape(n, 2)
        bdot = xd[1:] - xd[:-1]
        r = np.einsum('jab,jb->ja', H, bdot)           # d(phi_dot_j)/d b_j
        nb = n - 1
        Psi = np.zeros((nb, n, 2))
        j = np.arange(nb)
        Psi[j, j] = -r
        Psi[j, j + 1] = r
        Psi = Psi.reshape(nb, 2 * n)
        R = Psi[1:] - Psi[:-1]                          # d theta_dot / d x
        thdot = G @ xdot
        W = np.zeros(n)
        W[1:-1] = self.Gam * thdot
        V = W[:-1] - W[1:]
        # Arm dashpots c bh bh^T bdot: their direction turns with the arm,
        # d(bh (bh . bdot))/db = ((bh . bdot) I + bh bdot^T) (I - bh bh^T) / L.
        L = np.sqrt(np.einsum('ij,ij->i', b, b))
        bh = b / L[:, None]
        s = np.einsum('ij,ij->i', bh, bdot)
        proj = np.eye(2) - bh[:, :, None] * bh[:, None, :]
        Wd = (s[:, None, None] * np.eye(2) + bh[:, :, None] * bdot[:, None, :]) @ proj
        Wd *= (self.c_bond / L)[:, None, None]
        return (G.T * self.Gam) @ R + self._assemble_blocks(V[:, None, None] * H + Wd, n)

    def _rhs(self, y: np.ndarray, want_jac: bool):
        """F(y) of the reduced first-order system, and (optionally) its approximate Jacobian A."""
        P = self.P
        if self.inertial:
            q, u = y[:self.nq], y[self.nq:]
            x = P @ q + self.c
            v = P @ u
            f, D, K, fdv = self._assemble(x, v, want_jac)
            rhs_u = P.T @ (f - D @ v)
            rail_dv = 0.0
            if self.p.slide_friction:       # Coulomb friction of the clamp on its rail, on its coordinate
                s_col, vs = self._slide_col, self.p.stick_velocity
                th = math.tanh(u[s_col] / vs)
                rhs_u[s_col] -= self.p.slide_friction * th
                rail_dv = self.p.slide_friction / vs * (1 - th * th)
            minv = 1.0 / np.diag(self.mass_q)
            F = np.concatenate((u, minv * rhs_u))
            if not want_jac:
                return F, None
            Kq = P.T @ (K + self._damping_jacobian(v)) @ P
            Dq = P.T @ ((D + np.diag(fdv)) @ P)
            if rail_dv:
                Dq[self._slide_col, self._slide_col] += rail_dv
            nq = self.nq
            A = np.zeros((2 * nq, 2 * nq))
            A[:nq, nq:] = np.eye(nq)
            A[nq:, :nq] = -minv[:, None] * Kq
            A[nq:, nq:] = -minv[:, None] * Dq
            return F, A
        x = P @ y + self.c
        f, D, K, _ = self._assemble(x, None, want_jac)
        Mq = P.T @ D @ P
        rhs = P.T @ f
        try:
            if want_jac:
                lu = lu_factor(Mq, check_finite=False)
                F = lu_solve(lu, rhs, check_finite=False)
                Cv = self._damping_jacobian(P @ F)
                A = -lu_solve(lu, P.T @ (K + Cv) @ P, check_finite=False)
            else:
                F = np.linalg.solve(Mq, rhs)
                A = None
        except (LinAlgError, np.linalg.LinAlgError):
            raise SingularDynamics('overdamped dynamics are singular for this chain (a bond can stretch '
                                   'without changing an angle): set substrate_friction > 0 or mass > 0')
        if want_jac and (np.linalg.cond(Mq) > 1e14 or not np.all(np.isfinite(F))):
            raise SingularDynamics('overdamped dynamics are singular for this chain (a bond can stretch '
                                   'without changing an angle): set substrate_friction > 0 or mass > 0')
        return F, A

    # ---------------------------------------------------------------- state vector helpers
    def _y(self) -> np.ndarray:
        return np.concatenate((self.q, self.u)) if self.inertial else self.q.copy()

    def _set_y(self, y: np.ndarray) -> None:
        if self.inertial:
            self.q, self.u = y[:self.nq].copy(), y[self.nq:].copy()
        else:
            self.q = y.copy()

    def _compute_scale(self) -> np.ndarray:
        """Absolute error scale per coordinate of y (depends on rtol, l0 and Gamma/B only)."""
        tol = self.p.rtol
        pos_scale = tol * self.l0
        if self.inertial:
            vel_scale = tol * self.l0 / max(self.p.time_unit, 1e-6)
            return np.concatenate((np.full(self.nq, pos_scale), np.full(self.nq, vel_scale)))
        return np.full(self.nq, pos_scale)

    # ---------------------------------------------------------------- integration
    def advance(self, duration: float) -> None:
        """Integrate for ``duration`` seconds with the current motor torques (or law) held."""
        t_end = self.t + duration
        if self.nq == 0 or duration <= 0:
            self.t = max(t_end, self.t)
            return
        y = self._y()
        if not np.isfinite(y).all():
            raise SimulationDiverged(self.t, self._worst_vertex(y), 'the state is non-finite')
        x_start = None if self.inertial else self.x_flat()
        t_start = self.t
        if self.backend == 'numba':
            y = self._advance_compiled(y, duration)
        else:
            y = self._advance_numpy(y, t_end, duration)
        self._h = min(self._h, self.p.control_period)
        self.t = t_end
        self._set_y(y)
        if not self.inertial:
            dt = self.t - t_start
            self._v_lag = (self.x_flat() - x_start) / dt if dt > 0 else self._v_lag

    def _advance_numpy(self, y: np.ndarray, t_end: float, duration: float) -> np.ndarray:
        """The reference step loop: ROS4 steps with error control until t_end."""
        h = min(self._h, duration)
        n_eye = np.eye(len(y))
        while self.t < t_end - 1e-15 * max(1.0, abs(t_end)):
            h = min(h, t_end - self.t)
            y_new, err = self._ros4_step(y, h, n_eye, self._err_scale)
            if err <= 1.0:
                y = y_new
                self.t += h
                self.stats.steps += 1
                fac = 4.0 if err == 0 else min(4.0, max(0.2, 0.9 * err ** -0.25))
                self._h = h * fac
                h = self._h
            else:
                self.stats.rejected += 1
                h *= 0.2 if not np.isfinite(err) else max(0.2, 0.9 * err ** -0.25)
                if h < 1e-12 * max(1.0, duration):
                    self._set_y(y)
                    raise SimulationDiverged(self.t, self._worst_vertex(y_new), 'step size collapsed '
                                             '(state became non-finite or the dynamics are too stiff)')
        return y

    def _ros4_step(self, y: np.ndarray, h: float, n_eye: np.ndarray, scale: np.ndarray):
        """One step of Shampine's ROS4 (order 4, embedded order 3): (y_new, scaled error norm)."""
        F0, A = self._rhs(y, True)
        self.stats.jac_evals += 1
        try:
            lu = lu_factor(n_eye / (ROS4_GAMMA * h) - A, check_finite=False)
        except (LinAlgError, ValueError):
            raise SimulationDiverged(self.t, self._worst_vertex(y), 'singular step matrix')
        a21, a31, a32, c21, c31, c32, c41, c42, c43, b1, b2, b3, b4, e1, e2, e3, e4 = ROS4
        g1 = lu_solve(lu, F0, check_finite=False)
        F1, _ = self._rhs(y + a21 * g1, False)
        g2 = lu_solve(lu, F1 + (c21 / h) * g1, check_finite=False)
        F2, _ = self._rhs(y + a31 * g1 + a32 * g2, False)
        g3 = lu_solve(lu, F2 + (c31 * g1 + c32 * g2) / h, check_finite=False)
        g4 = lu_solve(lu, F2 + (c41 * g1 + c42 * g2 + c43 * g3) / h, check_finite=False)
        self.stats.rhs_evals += 3
        y_new = y + b1 * g1 + b2 * g2 + b3 * g3 + b4 * g4
        err = float(np.max(np.abs(e1 * g1 + e2 * g2 + e3 * g3 + e4 * g4) / scale)) if len(y) else 0.0
        if not np.isfinite(err) or not np.all(np.isfinite(y_new)):
            err = math.inf
        return y_new, err

    def _worst_vertex(self, y: np.ndarray) -> int:
        bad = ~np.isfinite(y[:self._n_free_cols])
        if bad.any():
            node = self.free_nodes[np.flatnonzero(bad)[0] // 2]
            idx = np.flatnonzero(self.vertex_node == node)
            if len(idx):
                return int(idx[0])
        return -1

    def check_dynamics(self) -> None:
        """Raise :class:`SingularDynamics` now where the first step would: an overdamped chain
        (mass 0) whose friction and damping leave a motion free (a free chain without substrate
        friction). A distributed run checks this before it starts any process."""
        if not self.inertial:
            with warnings.catch_warnings():           # the singular LU is reported by the error below
                warnings.simplefilter('ignore', LinAlgWarning)
                self._rhs(self._y(), True)

    def step(self, torques=None, duration: Optional[float] = None) -> None:
        """One control tick: hold ``torques`` (per vertex, N m) for one control period."""
        if torques is not None:
            t = np.asarray(torques, float)
            self.motor = np.where(self.has_hinge, t, 0.0)
        if duration is None:     # exact tick times, no accumulated rounding
            duration = (self.tick + 1) * self.p.control_period - self.t
            if abs(duration - self.p.control_period) > 1e-9 * self.p.control_period:
                duration = self.p.control_period     # off the tick grid (explicit durations were used)
        self._lower()
        try:
            if self.bed is not None:   # the beads move over this tick; their mean push is held on the chain
                X = self.node_positions()
                self.f_ext = self.bed.step(X, self.node_velocities(), duration).reshape(-1)
            self.advance(duration)
        except SystemError as exc:
            # Ctrl-C inside a compiled kernel: numba's dispatcher may return its result with the
            # KeyboardInterrupt pending, which Python reports as a SystemError caused by it. Raise the
            # interrupt itself, so that whoever runs the engine stops as on any Ctrl-C.
            if isinstance(exc.__cause__, KeyboardInterrupt):
                raise exc.__cause__ from None
            raise
        self.tick += 1

    def _lower(self) -> None:
        """Place the fixed end of a standing chain that is being lowered (ground_ramp, lower_by) for this
        tick: at a constant speed, where it is at the tick's end."""
        if not self._lower_shift.any():
            return
        done = min(1.0, (self.t + self.p.control_period) / self._lower_time) if self._lower_time > 0 else 1.0
        fixed2 = np.repeat(self.fixed, 2)
        self.c[fixed2] = self._c_start[fixed2] + np.tile(self._lower_shift * done, int(self.fixed.sum()))

    def project_to_arms(self, iterations: int = 20) -> float:
        """Move the free coordinates (minimum-norm Gauss-Newton) until every arm has length l0.

        The arms of the robot are rigid; a configuration with stretched bonds would start a stiff
        transient of no physical meaning. Returns the largest remaining |L - l0| [m].
        """
        if self.nq == 0:
            return 0.0
        err = np.inf
        for _ in range(iterations):
            X = self.node_positions()
            b, L2 = self._bonds(X)
            L = np.sqrt(L2)
            c = L - self.l0
            err = float(np.max(np.abs(c)))
            if err < 1e-13 * self.l0:
                break
            bh = b / L[:, None]
            n = self.n_nodes
            J = np.zeros((n - 1, n, 2))
            j = np.arange(n - 1)
            J[j, j] = -bh
            J[j, j + 1] = bh
            Jq = J.reshape(n - 1, 2 * n) @ self.P
            dq = np.linalg.lstsq(Jq, -c, rcond=None)[0]
            self.q = self.q + dq
        return err

    # ---------------------------------------------------------------- perturbations and schedule
    def kick(self, vertex: int, mode: str, dx: float, dy: float, project: bool = True) -> None:
        """Apply an impulse [N s] (inertial only) or a displacement [m] to one free vertex.

        A displacement is followed by :meth:`project_to_arms` (the arms are rigid), which spreads it
        over the neighbours; ``project=False`` keeps it local (linear-response tests).
        """
        col = self.check_kick(vertex, mode, dx, dy)
        if mode == 'impulse':
            self.u[col] += dx / self.p.mass
            self.u[col + 1] += dy / self.p.mass
        else:                              # the hand moves the vertex; the rigid arms follow
            self.q[col] += dx
            self.q[col + 1] += dy
            if project:
                self.project_to_arms()

    def check_kick(self, vertex: int, mode: str, dx: float, dy: float) -> int:
        """Raise ValueError (field, value, why) for a kick :meth:`kick` cannot apply; else return the
        column of the vertex's x coordinate among the free coordinates."""
        if not 0 <= vertex < self.p.n_vertices:
            raise ValueError(f'vertex = {vertex} is not allowed: must be in [0, {self.p.n_vertices - 1}]')
        node = int(self.vertex_node[vertex])
        if self.fixed[node]:
            raise ValueError(f'vertex = {vertex} is clamped and cannot be kicked')
        if not (math.isfinite(dx) and math.isfinite(dy)):
            raise ValueError(f'kick ({dx}, {dy}) is not allowed: must be finite')
        if mode not in ('impulse', 'displacement'):
            raise ValueError(f"mode = {mode!r} is not allowed: 'impulse' or 'displacement'")
        if mode == 'impulse' and not self.inertial:
            raise ValueError('mode = impulse is not allowed with overdamped dynamics (mass = 0): use displacement')
        return 2 * int(np.flatnonzero(self.free_nodes == node)[0])

    def set_strain(self, strain: float) -> None:
        """Move the right clamp so that the compression is ``strain`` (schedule of the protocol)."""
        new = self.p.replace(strain=float(strain)).validate()
        delta = (new.compression() - self.p.compression()) * self._dir
        for i in self._right_fixed:
            self.c[2 * i:2 * i + 2] -= delta
        self.p = new

    # ---------------------------------------------------------------- energetics (validation)
    def energy(self) -> float:
        """Elastic energy of hinges and bonds (+ kinetic if inertial) [J]."""
        b, L2 = self._bonds(self.node_positions())
        dth = self._node_dtheta(b)
        e = 0.5 * float(np.sum(self.B * dth ** 2)) + 0.5 * self.k * float(np.sum((np.sqrt(L2) - self.l0) ** 2))
        if self.inertial:
            e += 0.5 * float(self.u @ self.mass_q @ self.u)
        return e

    def rates(self):
        """(dissipation rate [W], motor power input [W]) at the current state."""
        y = self._y()
        F, _ = self._rhs(y, False)
        qdot = F[:self.nq]
        xdot = self.P @ qdot
        X = self.node_positions()
        b, L2 = self._bonds(X)
        Phi, _ = self._grad_phi(b, L2)
        G = Phi[1:] - Phi[:-1]
        thdot = G @ xdot
        diss = float(np.sum(self.Gam * thdot ** 2)) + self.beta * float(xdot @ xdot)
        motor = np.zeros(self.n_nodes)
        motor[self.vertex_node] = self.motor
        power_in = -float(np.sum(motor[1:-1] * thdot))
        return diss, power_in
