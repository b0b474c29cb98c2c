"""The follower truss by hand (sim_bridge/physics/fourbar.py): with rigid arms it has a rest point at
every force, and the engine's truss comes to rest at one; its flat state's Jacobian is the engine's
and has real eigenvalues (no critical exceptional point)."""
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import fsolve

from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from sim_bridge.physics import ChainEngine
from sim_bridge.physics.fourbar import balance, flat_jacobian, loop

STRAIN = 0.04                       # the follower scenario's
TOL_SHAPE = 1e-9                    # [l0] geometry of the loop
# The engine's arms are springs (k l0^2/B = 1000): at F = 1 N they stretch or shorten by up to
# 2 F / k = 0.0075 l0; with 100x stiffer arms at 10 N by 0.0075 l0 again.
TOL_ENGINE_REST = 0.015             # [l0] engine rest shape vs the rigid-arm rest point
# The hand Jacobian takes every arm as l0 (1 - strain) long; the engine's differ by +-F / k (0.5 % of
# the eigenvalues at 3 N, 1.1 % at 10 N; the points below have |F| <= 3 N).
TOL_FLAT = 0.01                     # eigenvalues, relative to the larger of the pair
FORCES_N = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, -0.1, -0.3, -1.0, -3.0, -10.0)   # the report's grid


def test_the_loop_is_the_rigid_pinned_truss_through_both_arches():
    P = loop(STRAIN, 4001)
    d = 3 * (1 - STRAIN)
    assert np.abs(np.linalg.norm(np.diff(P, axis=1), axis=2) - 1).max() < TOL_SHAPE
    assert np.abs(P[:, 0]).max() == 0 and np.abs(P[:, 3] - [d, 0]).max() == 0
    assert P[:, 1, 1].max() > 0.3 and P[:, 1, 1].min() < -0.3          # arch up and arch down
    steps = np.linalg.norm((np.roll(P, -1, 0) - P).reshape(len(P), -1), axis=1)
    assert steps.max() < 0.01                                           # closed: no jump, also at the seam


def test_passive_rest_points_are_the_two_symmetric_arches():
    b = balance(STRAIN, 0.0)
    d = 3 * (1 - STRAIN)
    x1 = (d - 1) / 2                                # by symmetry: nodes 1 and 2 at equal height
    arch = np.array([[x1, math.sqrt(1 - x1 ** 2)], [x1 + 1, math.sqrt(1 - x1 ** 2)]])
    assert len(b.stable) == 2
    for sign in (1, -1):
        target = arch * [1, sign]
        assert min(np.abs(s[1:3] - target).max() for s in b.stable) < 1e-3


def test_follower_forces_do_work_round_the_loop_yet_leave_a_rest_point_for_every_force():
    """Not conservative (net work per turn), so a rest point at every force is not trivially true."""
    b = balance(STRAIN, 1.0)
    assert abs(b.work_per_turn) > 0.3
    assert b.force_sign_changes == 4               # the reason: the forces push both ways round the loop
    for f in np.linspace(-200, 200, 81):
        b = balance(STRAIN, float(f), 4001)
        assert b.rest_points >= 2, f
        assert len(b.stable) == 2, f                # a mirror pair (the forces are symmetric in y)


@pytest.mark.parametrize('force, stiffer', [(0.1, 1), (1.0, 1), (-1.0, 1), (-10.0, 100)])
def test_the_engines_follower_truss_rests_at_a_stable_rest_point(force, stiffer):
    """At -10 N the scenario's arms stretch by 7 % and the shape is 0.14 l0 off; 100x stiffer arms
    bring it to the rigid-arm rest point (the gap falls as 1/k)."""
    k = stiffer * load('follower').chain.k_bond               # the scenario's arms, ``stiffer`` times stiffer
    scn = load('follower', {'follower_force': str(force), 'bond_stiffness': str(k)})
    run = run_local(scn)
    assert run.error is None and not run.summary['snapping']
    pos = np.asarray(run.recording.positions[-1]).reshape(-1, 2)
    l0, B = scn.chain.arm_length, scn.chain.hinge_stiffness
    rel = (pos - pos[0]) / l0
    b = balance(STRAIN, force * l0 / B)
    assert min(np.abs(s - rel).max() for s in b.stable) < TOL_ENGINE_REST


def _engine_flat_modes(strain: float, force: float, **ends: str) -> tuple[np.ndarray, object]:
    """Eigenvalues [1/s] of the engine's follower truss about its flat equilibrium, transverse modes:
    the equilibrium by a root solve of the x components (the y ones vanish on the line), the Jacobian
    by central differences of the engine's right-hand side (numpy backend). ``ends``: other
    ``left_end``/``right_end`` than the scenario's pins."""
    scn = load('follower', {'strain': str(strain), 'follower_force': str(force), 'initial_kick': '0', **ends})
    eng = ChainEngine(scn.chain, backend='numpy')
    X = eng.positions()
    n = scn.chain.n_vertices
    q0 = np.array([X[0] + (X[-1] - X[0]) * i / (n - 1) for i in range(n)])[eng.free_nodes].reshape(-1)
    ix, iy = np.arange(0, len(q0), 2), np.arange(1, len(q0), 2)

    def rhs(q):
        return eng._rhs(q, False)[0]

    def rhs_x(xs):
        q = q0.copy()
        q[ix] = xs
        return rhs(q)[ix]
    with warnings.catch_warnings():              # judged by the residual below
        warnings.simplefilter('ignore', RuntimeWarning)
        q0[ix] = fsolve(rhs_x, q0[ix], xtol=1e-13)
    assert np.abs(rhs(q0)).max() < 1e-9
    h = 1e-8
    A = np.array([(rhs(q0 + h * e) - rhs(q0 - h * e)) / (2 * h) for e in np.eye(len(q0))]).T
    return np.linalg.eigvals(A[np.ix_(iy, iy)]), scn.chain


@pytest.mark.parametrize('strain, force', [(0.002, 0.0), (0.002, 1.0), (0.004, -1.0), (0.008, 3.0), (0.04, 0.3)])
def test_the_hand_jacobian_of_the_flat_truss_is_the_engines(strain, force):
    w, c = _engine_flat_modes(strain, force)
    eta, B, l0 = c.substrate_friction, c.hinge_stiffness, c.arm_length
    J = flat_jacobian(strain, force * l0 / B, c.k_bond * l0 ** 2 / B, c.hinge_damping / (eta * l0 ** 2))
    hand = np.sort(np.linalg.eigvals(J).real * B / (eta * l0 ** 2))
    ours = np.sort(w.real)
    assert np.abs(ours - hand).max() < TOL_FLAT * np.abs(hand).max(), (ours, hand)


@pytest.mark.parametrize('strain', [0.001, 0.004, 0.04])
def test_the_engines_flat_follower_truss_has_real_eigenvalues_at_every_force(strain):
    """No complex pair, so no critical exceptional point (the SI's claim) and no Hopf of the flat state."""
    for force in FORCES_N:
        w, _ = _engine_flat_modes(strain, force)
        assert np.abs(w.imag).max() <= 1e-9 * np.abs(w).max(), (strain, force, w)


def test_the_flat_truss_buckles_at_the_euler_strain_of_its_arms():
    """Independent of the follower force's algebra: at F = 0 the symmetric mode turns unstable at
    k l0^2 e / B = 1 and the antisymmetric one at 3 (hand, to O(e)), and the engine agrees."""
    c = load('follower').chain
    kt = c.k_bond * c.arm_length ** 2 / c.hinge_stiffness
    for e_crit in (1 / kt, 3 / kt):
        below = np.linalg.eigvals(flat_jacobian(0.99 * e_crit, 0.0, kt)).real
        above = np.linalg.eigvals(flat_jacobian(1.01 * e_crit, 0.0, kt)).real
        assert np.sum(above > 0) == np.sum(below > 0) + 1
    assert np.sort(_engine_flat_modes(0.9 / kt, 0.0)[0].real)[-1] < 0 < np.sort(_engine_flat_modes(1.1 / kt, 0.0)[0].real)[-1]


def test_with_a_free_end_the_follower_chain_flutters_through_a_hopf_apart_from_its_exceptional_point():
    """One end clamped, the other free (not the SI's pinned truss; strain 0). The two transverse modes
    merge into a complex pair at ~0.31 N (an exceptional point, both still decaying), and the pair
    turns unstable at ~1.08 N (a Hopf, 2.85 Hz): flutter, as in Beck's column, with the exceptional
    point and the instability apart. At a critical exceptional point they would coincide."""
    free = {'left_end': 'clamped', 'right_end': 'free'}
    real, _ = _engine_flat_modes(0.0, 0.25, **free)
    assert np.abs(real.imag).max() == 0 and real.real.max() < 0, real
    for force, growing in ((0.4, False), (1.0, False), (1.2, True)):
        w, _ = _engine_flat_modes(0.0, force, **free)
        lead = w[np.argmax(w.real)]
        assert abs(lead.imag) > 1.0 and (lead.real > 0) == growing, (force, w)
    w, _ = _engine_flat_modes(0.0, 1.1, **free)
    assert abs(w[np.argmax(w.real)].imag) / (2 * np.pi) == pytest.approx(2.85, abs=0.05)
