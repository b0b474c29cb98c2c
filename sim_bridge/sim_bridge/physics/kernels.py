"""Compiled (numba) twin of the engine's zero-order-hold integration: the fast path.

``ChainEngine`` keeps the readable numpy implementation (``_assemble``, ``_rhs``, ``_ros4_step``):
it is the reference, it serves the continuous torque-law mode, and ``tests/test_physics.py`` checks
that both give the same trajectories. This module computes exactly the same model with loops over
bonds and hinges, in three layers:

* ``_assemble``: node forces f(x), damping matrix D(x), and (for the Jacobian) the stiffness
  K = -df/dx and the damping Jacobian d(D(x) xdot)/dx, all dense (2n x 2n) but filled band by band.
* ``_reduce_mat`` / ``_reduce_vec``: the generalised coordinates x = P q + c. The kernel requires
  that every row of P has at most one non-zero (true for free nodes, clamps, braces and sliding
  clamps), so P^T M P is a scatter, not a product.
* ``advance``: Shampine's ROS4 with step-size control over one control period, entirely compiled.
  Inertial systems solve the stage equations through the Schur complement
  S = Kq + Dq / (gamma h) + Mq / (gamma h)^2 (size nq instead of 2 nq); overdamped systems solve
  (Mq / (gamma h) + Kq) g = Mq r. A small LU with partial pivoting does the factorisations.

Status codes returned by ``advance``: 0 done, 1 singular overdamped friction/damping matrix,
2 singular step matrix, 3 step size collapsed (non-finite state or too stiff).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .engine import ROS4, ROS4_GAMMA

# Float parameters, packed by ChainEngine._kernel_consts in this order.
K_BOND, L0, C_BOND, BETA, OFFS, GFX, GFY, GROUND, GROUND_Y, KC, MU, VS, INERTIAL, RAIL_F, RAIL_COL = range(15)

# The engine's ROS4 tableau, written out here on purpose: numba compiles module constants into its
# cache and only notices edits of this file, not of engine.py. The assertion keeps the two equal.
GAM = 0.5
A21, A31, A32 = 2.0, 48 / 25, 6 / 25
C21, C31, C32, C41, C42, C43 = -8.0, 372 / 25, 12 / 5, -112 / 125, -54 / 125, -2 / 5
B1, B2, B3, B4 = 19 / 9, 1 / 2, 25 / 108, 125 / 108
E1, E2, E3, E4 = 17 / 54, 7 / 36, 0.0, 125 / 108
assert (GAM, (A21, A31, A32, C21, C31, C32, C41, C42, C43, B1, B2, B3, B4, E1, E2, E3, E4)) == (ROS4_GAMMA, ROS4)


@njit(cache=True)
def _add_block(M, i, j, q00, q01, q10, q11):
    """M += [[Q, -Q], [-Q, Q]] on the node pair (i, j)."""
    M[2 * i, 2 * i] += q00
    M[2 * i, 2 * i + 1] += q01
    M[2 * i + 1, 2 * i] += q10
    M[2 * i + 1, 2 * i + 1] += q11
    M[2 * j, 2 * j] += q00
    M[2 * j, 2 * j + 1] += q01
    M[2 * j + 1, 2 * j] += q10
    M[2 * j + 1, 2 * j + 1] += q11
    M[2 * i, 2 * j] -= q00
    M[2 * i, 2 * j + 1] -= q01
    M[2 * i + 1, 2 * j] -= q10
    M[2 * i + 1, 2 * j + 1] -= q11
    M[2 * j, 2 * i] -= q00
    M[2 * j, 2 * i + 1] -= q01
    M[2 * j + 1, 2 * i] -= q10
    M[2 * j + 1, 2 * i + 1] -= q11


@njit(cache=True)
def _hinge_stencil(p, h, g):
    """d theta_h / dx on nodes h, h+1, h+2 (6 numbers) from the bond gradients p (nb, 2)."""
    g[0] = p[h, 0]
    g[1] = p[h, 1]
    g[2] = -p[h, 0] - p[h + 1, 0]
    g[3] = -p[h, 1] - p[h + 1, 1]
    g[4] = p[h + 1, 0]
    g[5] = p[h + 1, 1]


@njit(cache=True)
def _assemble(x, v, motor, B, Gam, fp, obst, fext, want_jac, f, D, K, fdv, geo_p, geo_H):
    """Fill f, D (and K, fdv when want_jac) at positions x; v is the velocity used by friction."""
    n = x.shape[0] // 2
    nb = n - 1
    nh = n - 2
    k, l0, cb = fp[K_BOND], fp[L0], fp[C_BOND]
    f[:] = 0.0
    D[:, :] = 0.0
    if want_jac:
        K[:, :] = 0.0
        fdv[:] = 0.0
    L = np.empty(nb)
    bx = np.empty(nb)
    by = np.empty(nb)
    for j in range(nb):
        bx[j] = x[2 * j + 2] - x[2 * j]
        by[j] = x[2 * j + 3] - x[2 * j + 1]
        L2 = bx[j] * bx[j] + by[j] * by[j]
        L[j] = math.sqrt(L2)
        geo_p[j, 0] = -by[j] / L2
        geo_p[j, 1] = bx[j] / L2
        L4 = L2 * L2
        geo_H[j, 0] = 2 * bx[j] * by[j] / L4
        geo_H[j, 1] = (by[j] * by[j] - bx[j] * bx[j]) / L4
    T = np.zeros(n)
    for h in range(nh):
        cr = bx[h] * by[h + 1] - by[h] * bx[h + 1]
        dt = bx[h] * bx[h + 1] + by[h] * by[h + 1]
        T[h + 1] = B[h] * (math.atan2(cr, dt) + fp[OFFS]) + motor[h + 1]
    g = np.empty(6)
    for j in range(nb):
        U = T[j] - T[j + 1]
        ux, uy = U * geo_p[j, 0], U * geo_p[j, 1]
        s = k * (L[j] - l0) / L[j]
        f[2 * j] += ux + s * bx[j]
        f[2 * j + 1] += uy + s * by[j]
        f[2 * j + 2] -= ux + s * bx[j]
        f[2 * j + 3] -= uy + s * by[j]
        hx, hy = bx[j] / L[j], by[j] / L[j]
        _add_block(D, j, j + 1, cb * hx * hx, cb * hx * hy, cb * hx * hy, cb * hy * hy)
        if want_jac:
            t = 1.0 - l0 / L[j]
            o00, o01, o11 = hx * hx, hx * hy, hy * hy
            H00, H01 = geo_H[j, 0], geo_H[j, 1]
            _add_block(K, j, j + 1, k * (o00 + t * (1 - o00)) + U * H00, k * (o01 - t * o01) + U * H01,
                       k * (o01 - t * o01) + U * H01, k * (o11 + t * (1 - o11)) - U * H00)
    for h in range(nh):
        _hinge_stencil(geo_p, h, g)
        r0 = 2 * h
        for a in range(6):
            for b in range(6):
                gg = g[a] * g[b]
                D[r0 + a, r0 + b] += Gam[h] * gg
                if want_jac:
                    K[r0 + a, r0 + b] += B[h] * gg
    for i in range(n):
        f[2 * i] += fp[GFX] + fext[2 * i]
        f[2 * i + 1] += fp[GFY] + fext[2 * i + 1]
        D[2 * i, 2 * i] += fp[BETA]
        D[2 * i + 1, 2 * i + 1] += fp[BETA]
    if fp[GROUND] > 0:
        kc, mu, vs = fp[KC], fp[MU], fp[VS]
        for i in range(n):
            pen = fp[GROUND_Y] - x[2 * i + 1]
            if pen > 0:
                N_ = kc * pen
                f[2 * i + 1] += N_
                if want_jac:
                    K[2 * i + 1, 2 * i + 1] += kc
                vx = v[2 * i]
                if fp[INERTIAL] > 0:
                    th = math.tanh(vx / vs)
                    f[2 * i] -= mu * N_ * th
                    if want_jac:
                        fdv[2 * i] = mu * N_ / vs * (1 - th * th)
                else:
                    speed = abs(vx)
                    c = mu * N_ * math.tanh(speed / vs) / speed if speed > 1e-12 else mu * N_ / vs
                    D[2 * i, 2 * i] += c
    for o in range(obst.shape[0]):
        ox, oy, r = obst[o, 0], obst[o, 1], obst[o, 2]
        for i in range(n):
            dx, dy = x[2 * i] - ox, x[2 * i + 1] - oy
            dist = math.hypot(dx, dy)
            if dist < r:
                dd = max(dist, 1e-12)
                f[2 * i] += fp[KC] * (r - dist) * dx / dd
                f[2 * i + 1] += fp[KC] * (r - dist) * dy / dd
                if want_jac:
                    K[2 * i, 2 * i] += fp[KC]
                    K[2 * i + 1, 2 * i + 1] += fp[KC]
    return L, bx, by


@njit(cache=True)
def _add_damping_jacobian(K, xd, L, bx, by, Gam, fp, geo_p, geo_H):
    """K += d(D(x) xdot)/dx at fixed xdot (hinge dampers and the turning arm dashpots)."""
    n = xd.shape[0] // 2
    nb = n - 1
    cb = fp[C_BOND]
    rr = np.empty((nb, 2))
    for j in range(nb):
        dbx = xd[2 * j + 2] - xd[2 * j]
        dby = xd[2 * j + 3] - xd[2 * j + 1]
        H00, H01 = geo_H[j, 0], geo_H[j, 1]
        rr[j, 0] = H00 * dbx + H01 * dby
        rr[j, 1] = H01 * dbx - H00 * dby
    W = np.zeros(n)
    g = np.empty(6)
    R = np.empty(6)
    for h in range(n - 2):
        _hinge_stencil(geo_p, h, g)
        _hinge_stencil(rr, h, R)
        r0 = 2 * h
        thdot = 0.0
        for a in range(6):
            thdot += g[a] * xd[r0 + a]
        W[h + 1] = Gam[h] * thdot
        for a in range(6):
            for b in range(6):
                K[r0 + a, r0 + b] += Gam[h] * g[a] * R[b]
    for j in range(nb):
        V = W[j] - W[j + 1]
        H00, H01 = geo_H[j, 0], geo_H[j, 1]
        dbx = xd[2 * j + 2] - xd[2 * j]
        dby = xd[2 * j + 3] - xd[2 * j + 1]
        hx, hy = bx[j] / L[j], by[j] / L[j]
        s = hx * dbx + hy * dby
        # (s I + bh bdot^T) (I - bh bh^T) c / L
        m00, m01 = s + hx * dbx, hx * dby
        m10, m11 = hy * dbx, s + hy * dby
        p00, p01, p11 = 1 - hx * hx, -hx * hy, 1 - hy * hy
        c = cb / L[j]
        w00 = c * (m00 * p00 + m01 * p01)
        w01 = c * (m00 * p01 + m01 * p11)
        w10 = c * (m10 * p00 + m11 * p01)
        w11 = c * (m10 * p01 + m11 * p11)
        _add_block(K, j, j + 1, V * H00 + w00, V * H01 + w01, V * H01 + w10, -V * H00 + w11)


@njit(cache=True)
def _reduce_mat(M, col, coef, out):
    """out = P^T M P for a P with at most one non-zero per row (col < 0: none)."""
    out[:, :] = 0.0
    m = M.shape[0]
    for r in range(m):
        cr = col[r]
        if cr < 0:
            continue
        for s in range(m):
            cs = col[s]
            if cs >= 0:
                out[cr, cs] += coef[r] * coef[s] * M[r, s]


@njit(cache=True)
def _reduce_vec(v, col, coef, out):
    out[:] = 0.0
    for r in range(v.shape[0]):
        if col[r] >= 0:
            out[col[r]] += coef[r] * v[r]


@njit(cache=True)
def _expand(q, col, coef, c, out):
    for r in range(out.shape[0]):
        out[r] = c[r] + (coef[r] * q[col[r]] if col[r] >= 0 else 0.0)


@njit(cache=True)
def _lu(A, piv):
    """In-place LU with partial pivoting; False when a pivot is negligible (singular)."""
    n = A.shape[0]
    amax = 0.0
    for i in range(n):
        for j in range(n):
            amax = max(amax, abs(A[i, j]))
    if not amax > 0 or not math.isfinite(amax):
        return False
    for kk in range(n):
        p = kk
        best = abs(A[kk, kk])
        for i in range(kk + 1, n):
            if abs(A[i, kk]) > best:
                best = abs(A[i, kk])
                p = i
        piv[kk] = p
        if best <= 1e-13 * amax:
            return False
        if p != kk:
            for j in range(n):
                A[kk, j], A[p, j] = A[p, j], A[kk, j]
        inv = 1.0 / A[kk, kk]
        for i in range(kk + 1, n):
            A[i, kk] *= inv
            a = A[i, kk]
            if a != 0.0:
                for j in range(kk + 1, n):
                    A[i, j] -= a * A[kk, j]
    return True


@njit(cache=True)
def _lu_solve(A, piv, b):
    n = A.shape[0]
    x = b.copy()
    for kk in range(n):
        p = piv[kk]
        if p != kk:
            x[kk], x[p] = x[p], x[kk]
    for i in range(n):
        s = x[i]
        for j in range(i):
            s -= A[i, j] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]
    return x


@njit(cache=True)
def _stage_solve(r, inertial, S, piv_s, mass, gh, Dq):
    """Solve (I / (gamma h) - A) g = r through S (see the module docstring)."""
    nq = S.shape[0]
    if inertial:
        r1 = r[:nq]
        gq = _lu_solve(S, piv_s, mass * r[nq:] + mass * gh * r1 + Dq @ r1)
        out = np.empty(r.shape[0])
        out[:nq] = gq
        out[nq:] = gq * gh - r1
        return out
    return _lu_solve(S, piv_s, Dq @ r)


@njit(cache=True)
def _rhs(y, motor, B, Gam, fp, obst, fext, col, coef, c, minv, v_lag, want_jac, nq,
         f, D, K, fdv, geo_p, geo_H, x, v, Dq, Kq, Mq, piv):
    """F(y); with want_jac also Kq = P^T (K + Cv) P and Dq (inertial) or Mq (overdamped, LU'd)."""
    inertial = fp[INERTIAL] > 0
    out = np.empty(y.shape[0])
    if inertial:
        _expand(y[:nq], col, coef, c, x)
        zero = np.zeros(c.shape[0])
        _expand(y[nq:], col, coef, zero, v)
        L, bx, by = _assemble(x, v, motor, B, Gam, fp, obst, fext, want_jac, f, D, K, fdv, geo_p, geo_H)
        r = f - D @ v
        ru = np.empty(nq)
        _reduce_vec(r, col, coef, ru)
        rail_dv = 0.0
        if fp[RAIL_F] > 0:                 # Coulomb friction of a sliding clamp, on its coordinate
            s_col = int(fp[RAIL_COL])
            th = math.tanh(y[nq + s_col] / fp[VS])
            ru[s_col] -= fp[RAIL_F] * th
            rail_dv = fp[RAIL_F] / fp[VS] * (1.0 - th * th)
        out[:nq] = y[nq:]
        out[nq:] = minv * ru
        if want_jac:
            _add_damping_jacobian(K, v, L, bx, by, Gam, fp, geo_p, geo_H)
            _reduce_mat(K, col, coef, Kq)
            for i in range(fdv.shape[0]):
                D[i, i] += fdv[i]
            _reduce_mat(D, col, coef, Dq)
            if rail_dv > 0:
                s_col = int(fp[RAIL_COL])
                Dq[s_col, s_col] += rail_dv
        return out, True
    _expand(y, col, coef, c, x)
    L, bx, by = _assemble(x, v_lag, motor, B, Gam, fp, obst, fext, want_jac, f, D, K, fdv, geo_p, geo_H)
    _reduce_mat(D, col, coef, Mq)
    if want_jac:
        Dq[:, :] = Mq                     # keep the unfactored Mq for the step matrix
    rq = np.empty(nq)
    _reduce_vec(f, col, coef, rq)
    if not _lu(Mq, piv):
        return out, False
    out[:] = _lu_solve(Mq, piv, rq)
    for i in range(out.shape[0]):
        if not math.isfinite(out[i]):
            return out, False
    if want_jac:
        xd = np.empty(c.shape[0])
        zero = np.zeros(c.shape[0])
        _expand(out, col, coef, zero, xd)
        _add_damping_jacobian(K, xd, L, bx, by, Gam, fp, geo_p, geo_H)
        _reduce_mat(K, col, coef, Kq)
    return out, True


@njit(cache=True)
def advance(y, h, duration, motor, B, Gam, fp, obst, fext, col, coef, c, minv, v_lag, scale):
    """Integrate y over ``duration`` with ROS4 and error control.

    Returns (y, elapsed, next h, accepted steps, rejected steps, status)."""
    nq = col.max() + 1 if col.shape[0] else 0
    m = c.shape[0]
    n = m // 2
    inertial = fp[INERTIAL] > 0
    f = np.empty(m)
    D = np.empty((m, m))
    K = np.empty((m, m))
    fdv = np.empty(m)
    geo_p = np.empty((n - 1, 2))
    geo_H = np.empty((n - 1, 2))
    x = np.empty(m)
    v = np.empty(m)
    Dq = np.empty((nq, nq))
    Kq = np.empty((nq, nq))
    Mq = np.empty((nq, nq))
    S = np.empty((nq, nq))
    piv = np.empty(nq, np.int64)
    piv_s = np.empty(nq, np.int64)
    mass = np.empty(nq)
    if inertial:
        mass[:] = 1.0 / minv
    t = 0.0
    steps = 0
    rejected = 0
    ny = y.shape[0]
    y = y.copy()
    y_try = np.empty(ny)
    while t < duration - 1e-15 * max(1.0, duration):
        h = min(h, duration - t)
        gh = 1.0 / (GAM * h)
        F0, ok = _rhs(y, motor, B, Gam, fp, obst, fext, col, coef, c, minv, v_lag, True, nq,
                      f, D, K, fdv, geo_p, geo_H, x, v, Dq, Kq, Mq, piv)
        if not ok:
            return y, t, h, steps, rejected, 1
        if inertial:
            for i in range(nq):
                for j in range(nq):
                    S[i, j] = Kq[i, j] + Dq[i, j] * gh
                S[i, i] += mass[i] * gh * gh
        else:
            for i in range(nq):
                for j in range(nq):
                    S[i, j] = Kq[i, j] + Dq[i, j] * gh
        if not _lu(S, piv_s):
            return y, t, h, steps, rejected, 2

        g1 = _stage_solve(F0, inertial, S, piv_s, mass, gh, Dq)
        for i in range(ny):
            y_try[i] = y[i] + A21 * g1[i]
        F1, ok1 = _rhs(y_try, motor, B, Gam, fp, obst, fext, col, coef, c, minv, v_lag, False, nq,
                       f, D, K, fdv, geo_p, geo_H, x, v, Dq, Kq, Mq, piv)
        g2 = _stage_solve(F1 + (C21 / h) * g1, inertial, S, piv_s, mass, gh, Dq)
        for i in range(ny):
            y_try[i] = y[i] + A31 * g1[i] + A32 * g2[i]
        F2, ok2 = _rhs(y_try, motor, B, Gam, fp, obst, fext, col, coef, c, minv, v_lag, False, nq,
                       f, D, K, fdv, geo_p, geo_H, x, v, Dq, Kq, Mq, piv)
        g3 = _stage_solve(F2 + (C31 * g1 + C32 * g2) / h, inertial, S, piv_s, mass, gh, Dq)
        g4 = _stage_solve(F2 + (C41 * g1 + C42 * g2 + C43 * g3) / h, inertial, S, piv_s, mass, gh, Dq)
        err = 0.0
        finite = ok1 and ok2
        y_new = np.empty(ny)
        for i in range(ny):
            y_new[i] = y[i] + B1 * g1[i] + B2 * g2[i] + B3 * g3[i] + B4 * g4[i]
            e = abs(E1 * g1[i] + E2 * g2[i] + E3 * g3[i] + E4 * g4[i]) / scale[i]
            if not (math.isfinite(e) and math.isfinite(y_new[i])):
                finite = False
            elif e > err:
                err = e
        if not finite:
            err = math.inf
        if err <= 1.0:
            y = y_new
            t += h
            steps += 1
            h *= 4.0 if err == 0 else min(4.0, max(0.2, 0.9 * err ** -0.25))
        else:
            rejected += 1
            h *= 0.2 if not math.isfinite(err) else max(0.2, 0.9 * err ** -0.25)
            if h < 1e-12 * max(1.0, duration):
                return y, t, h, steps, rejected, 3
    return y, t, h, steps, rejected, 0


@njit(cache=True)
def node_dtheta(q, col, coef, c, offs):
    """theta - theta0 at every node (0 at the two chain ends) from the generalised coordinates."""
    m = c.shape[0]
    n = m // 2
    x = np.empty(m)
    _expand(q, col, coef, c, x)
    out = np.zeros(n)
    for a in range(1, n - 1):
        b0x, b0y = x[2 * a] - x[2 * a - 2], x[2 * a + 1] - x[2 * a - 1]
        b1x, b1y = x[2 * a + 2] - x[2 * a], x[2 * a + 3] - x[2 * a + 1]
        out[a] = math.atan2(b0x * b1y - b0y * b1x, b0x * b1x + b0y * b1y) + offs
    return out
