"""A granular bed of beads on the table (the digger, paper Fig. 4f), coupled to the chain.

How it fits
-----------
* **Beads.** Discs of radius r and mass m in the table plane, in a box open at the top: the ground
  line y = ground_y at the bottom and two walls at x = centre -+ width/2 (the paper's pile is "bound
  on three sides by the constraints of the table itself"). Forces: linear repulsion k * overlap with
  a normal dashpot between beads, with the walls and with the chain; effective gravity m g_eff;
  a viscous drag on the table (the beads roll on the air table, they do not float). With ``friction``
  mu > 0 (``bead_friction``), every contact also has a tangential force: a dashpot of the normal
  one's coefficient on the sliding velocity, capped at mu times the normal force (regularised Coulomb).
  The beads do not rotate, so it also stands for the resistance to rolling past each other.
* **The chain** is seen by the beads as capsules: every arm is a segment of radius ``chain_radius``
  between two nodes. A bead pressed by an arm pushes back on the arm's two nodes (split by where it
  touches), equal and opposite.
* **Coupling.** The bead dynamics are explicit (semi-implicit Euler, ``substeps`` per control tick;
  stable for dt < 2 sqrt(m/k) / ~10). During a tick the chain nodes move along their velocity at
  the tick's start; the reaction on the chain is averaged over the tick and held by the engine over
  the next tick as an external force, like the motor torques (zero-order hold). Operator splitting:
  first order in the tick, which is ~20x shorter than the beads' contact time at the defaults.
* Pure numpy + numba, no ROS. Bead-bead contacts use a cell list (cells of one bead diameter).
"""
from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError:            # pragma: no cover - numba is in requirements.txt
    def njit(*a, **k):
        return (lambda f: f) if not (a and callable(a[0])) else a[0]


@njit(cache=True)
def _friction(vt, f, mu, ct):
    """Tangential force on a body sliding at vt against its contact (normal force f): a dashpot ct,
    capped at Coulomb's mu f."""
    m = min(ct * abs(vt), mu * f)
    return -m if vt > 0 else m


@njit(cache=True)
def _bead_forces(pos, vel, r, k, c_n, mu, mass, drag, gx, gy, xmin, xmax, ymin, nodes, node_vel, rc,
                 cell, head, nxt, F, Fc):
    """Forces on beads (F) and reactions on chain nodes (Fc, accumulated) for one substep."""
    nb = pos.shape[0]
    F[:, 0] = mass * gx - drag * vel[:, 0]
    F[:, 1] = mass * gy - drag * vel[:, 1]
    # cell list over the box (beads above the walls' top still fall into the top row of cells)
    ncx = head.shape[0]
    ncy = head.shape[1]
    head[:, :] = -1
    for i in range(nb):
        cx = min(max(int((pos[i, 0] - xmin) / cell), 0), ncx - 1)
        cy = min(max(int((pos[i, 1] - ymin) / cell), 0), ncy - 1)
        nxt[i] = head[cx, cy]
        head[cx, cy] = i
    d2max = (2 * r) ** 2
    for i in range(nb):
        cx = min(max(int((pos[i, 0] - xmin) / cell), 0), ncx - 1)
        cy = min(max(int((pos[i, 1] - ymin) / cell), 0), ncy - 1)
        for ax in range(max(cx - 1, 0), min(cx + 2, ncx)):
            for ay in range(max(cy - 1, 0), min(cy + 2, ncy)):
                j = head[ax, ay]
                while j >= 0:
                    if j > i:
                        dx = pos[j, 0] - pos[i, 0]
                        dy = pos[j, 1] - pos[i, 1]
                        d2 = dx * dx + dy * dy
                        if d2 < d2max and d2 > 0:
                            d = math.sqrt(d2)
                            nx, ny = dx / d, dy / d
                            vn = (vel[j, 0] - vel[i, 0]) * nx + (vel[j, 1] - vel[i, 1]) * ny
                            f = max(k * (2 * r - d) - c_n * vn, 0.0)
                            F[i, 0] -= f * nx
                            F[i, 1] -= f * ny
                            F[j, 0] += f * nx
                            F[j, 1] += f * ny
                            if mu > 0 and f > 0:      # tangent (-ny, nx); j slides at vt relative to i
                                vt = -(vel[j, 0] - vel[i, 0]) * ny + (vel[j, 1] - vel[i, 1]) * nx
                                ft = _friction(vt, f, mu, c_n)
                                F[j, 0] -= ft * ny
                                F[j, 1] += ft * nx
                                F[i, 0] += ft * ny
                                F[i, 1] -= ft * nx
                    j = nxt[j]
    for i in range(nb):
        ov = r - (pos[i, 1] - ymin)                   # bottom (the ground line)
        if ov > 0:
            f = max(k * ov - c_n * vel[i, 1], 0.0)
            F[i, 1] += f
            if mu > 0:
                F[i, 0] += _friction(vel[i, 0], f, mu, c_n)
        ov = r - (pos[i, 0] - xmin)                   # left wall
        if ov > 0:
            f = max(k * ov - c_n * vel[i, 0], 0.0)
            F[i, 0] += f
            if mu > 0:
                F[i, 1] += _friction(vel[i, 1], f, mu, c_n)
        ov = r - (xmax - pos[i, 0])                   # right wall
        if ov > 0:
            f = max(k * ov + c_n * vel[i, 0], 0.0)
            F[i, 0] -= f
            if mu > 0:
                F[i, 1] += _friction(vel[i, 1], f, mu, c_n)
        for a in range(nodes.shape[0] - 1):           # the chain's arms, as capsules
            ax_, ay_ = nodes[a, 0], nodes[a, 1]
            sx, sy = nodes[a + 1, 0] - ax_, nodes[a + 1, 1] - ay_
            s2 = sx * sx + sy * sy
            u = ((pos[i, 0] - ax_) * sx + (pos[i, 1] - ay_) * sy) / s2 if s2 > 0 else 0.0
            u = min(max(u, 0.0), 1.0)
            dx = pos[i, 0] - (ax_ + u * sx)
            dy = pos[i, 1] - (ay_ + u * sy)
            d2 = dx * dx + dy * dy
            reach = r + rc
            if d2 < reach * reach and d2 > 0:
                d = math.sqrt(d2)
                nx, ny = dx / d, dy / d
                wvx = (1 - u) * node_vel[a, 0] + u * node_vel[a + 1, 0]
                wvy = (1 - u) * node_vel[a, 1] + u * node_vel[a + 1, 1]
                vn = (vel[i, 0] - wvx) * nx + (vel[i, 1] - wvy) * ny
                f = max(k * (reach - d) - c_n * vn, 0.0)
                F[i, 0] += f * nx
                F[i, 1] += f * ny
                Fc[a, 0] -= (1 - u) * f * nx
                Fc[a, 1] -= (1 - u) * f * ny
                Fc[a + 1, 0] -= u * f * nx
                Fc[a + 1, 1] -= u * f * ny
                if mu > 0 and f > 0:                  # the bead slides along the arm at vt
                    vt = -(vel[i, 0] - wvx) * ny + (vel[i, 1] - wvy) * nx
                    ft = _friction(vt, f, mu, c_n)
                    F[i, 0] -= ft * ny
                    F[i, 1] += ft * nx
                    Fc[a, 0] += (1 - u) * ft * ny
                    Fc[a, 1] -= (1 - u) * ft * nx
                    Fc[a + 1, 0] += u * ft * ny
                    Fc[a + 1, 1] -= u * ft * nx


@njit(cache=True)
def _substeps(pos, vel, nsub, dt, r, k, c_n, mu, mass, drag, gx, gy, xmin, xmax, ymin, nodes0, node_vel, rc,
              cell, head, nxt, Fc):
    nb = pos.shape[0]
    F = np.zeros((nb, 2))
    nodes = nodes0.copy()
    Fc[:, :] = 0.0
    for s in range(nsub):
        nodes[:, 0] = nodes0[:, 0] + node_vel[:, 0] * (s * dt)
        nodes[:, 1] = nodes0[:, 1] + node_vel[:, 1] * (s * dt)
        _bead_forces(pos, vel, r, k, c_n, mu, mass, drag, gx, gy, xmin, xmax, ymin, nodes, node_vel, rc,
                     cell, head, nxt, F, Fc)
        for i in range(nb):
            vel[i, 0] += dt * F[i, 0] / mass
            vel[i, 1] += dt * F[i, 1] / mass
            pos[i, 0] += dt * vel[i, 0]
            pos[i, 1] += dt * vel[i, 1]
    Fc /= nsub


class GranularBed:
    """The beads' state and their explicit dynamics; ``step`` returns the force on the chain nodes."""

    def __init__(self, *, beads: int, radius: float, mass: float, stiffness: float, drag: float, width: float,
                 centre_x: float, ground_y: float, gravity: tuple[float, float], chain_radius: float,
                 substeps: int, seed: int = 0, friction: float = 0.0):
        self.r, self.m, self.k, self.drag = radius, mass, stiffness, drag
        self.mu = float(friction)
        self.c_n = 2.0 * math.sqrt(stiffness * mass / 2) * 0.3      # 30 % of critical (reduced mass m/2)
        self.xmin, self.xmax, self.ymin = centre_x - width / 2, centre_x + width / 2, ground_y
        self.g = (float(gravity[0]), float(gravity[1]))
        self.rc = chain_radius
        self.substeps = int(substeps)
        self.pos = self._pack(beads, np.random.default_rng(seed))
        self.vel = np.zeros_like(self.pos)
        self.initial = self.pos.copy()
        self._cell = 2 * radius
        ncx = max(1, int(math.ceil(width / self._cell)))
        height = max(float(np.max(self.pos[:, 1]) - ground_y) * 4, width)
        self._head = -np.ones((ncx, max(1, int(math.ceil(height / self._cell)))), np.int64)
        self._next = np.zeros(beads, np.int64)

    def _pack(self, n: int, rng) -> np.ndarray:
        """Rows of beads from the ground up, one diameter apart, alternate rows offset (loose hexagonal)."""
        d = 2 * self.r * 1.02
        per_row = int((self.xmax - self.xmin - 2 * self.r) // d)
        if per_row < 1:
            raise ValueError(f'bed_width = {self.xmax - self.xmin} m is not allowed: narrower than one bead')
        pts = []
        row = 0
        while len(pts) < n:
            off = 0.5 * d if row % 2 else 0.0
            y = self.ymin + self.r * 1.01 + row * d * math.sqrt(3) / 2
            for c in range(per_row - (1 if row % 2 else 0)):
                if len(pts) < n:
                    pts.append((self.xmin + self.r * 1.01 + off + c * d, y))
            row += 1
        p = np.array(pts, float)
        return p + rng.uniform(-0.01, 0.01, p.shape) * self.r      # tiny jitter: no perfect lattice

    @property
    def dt(self) -> float:
        return self._dt

    def step(self, nodes: np.ndarray, node_vel: np.ndarray, duration: float) -> np.ndarray:
        """Advance the beads by ``duration`` with the chain's nodes moving at ``node_vel``; returns the
        mean force of the beads on every node over that time, (n, 2) [N]."""
        self._dt = duration / self.substeps
        Fc = np.zeros((nodes.shape[0], 2))
        _substeps(self.pos, self.vel, self.substeps, self._dt, self.r, self.k, self.c_n, self.mu, self.m, self.drag,
                  self.g[0], self.g[1], self.xmin, self.xmax, self.ymin, np.ascontiguousarray(nodes, float),
                  np.ascontiguousarray(node_vel, float), self.rc, self._cell, self._head, self._next, Fc)
        return Fc

    def settle(self, seconds: float, far_node: np.ndarray, tick: float) -> None:
        """Let the beads settle under gravity before the run, with the chain out of reach."""
        nodes = np.array([far_node, far_node + [1e-3, 0.0]], float)
        zero = np.zeros_like(nodes)
        for _ in range(int(round(seconds / tick))):
            self.step(nodes, zero, tick)
        self.initial = self.pos.copy()

    def surface_y(self) -> float:
        """Height of the bed's surface: the top of the highest 5 % of beads at rest."""
        return float(np.percentile(self.initial[:, 1], 95) + self.r)

    def hole_width(self, heights: np.ndarray) -> float:
        """Mean width [m] of the widest bead-free gap along horizontal bands at ``heights``.

        In each band (|y - h| < r) the gaps are the spaces between neighbouring bead surfaces and the
        walls; the hole is the widest of them. Averaged over the bands.
        """
        widths = []
        for h in heights:
            xs = np.sort(self.pos[np.abs(self.pos[:, 1] - h) < self.r, 0])
            edges = np.concatenate(([self.xmin + self.r], xs, [self.xmax - self.r]))
            widths.append(max(float(np.max(np.diff(edges))) - 2 * self.r, 0.0))
        return float(np.mean(widths)) if widths else 0.0

    def excavated_width(self) -> float:
        """Width [m] of the zone the displaced beads came from: 10-90 % span of their settled x."""
        moved = np.linalg.norm(self.pos - self.initial, axis=1) > 2 * self.r
        if moved.sum() < 2:
            return 0.0
        x = self.initial[moved, 0]
        return float(np.percentile(x, 90) - np.percentile(x, 10))

    def displaced(self) -> int:
        """Beads that moved by more than one diameter from where they settled."""
        return int(np.sum(np.linalg.norm(self.pos - self.initial, axis=1) > 2 * self.r))
