"""The follower truss with rigid arms (sim_bridge/physics/fourbar.py): why it never oscillates, and
that the engine's follower truss comes to rest where the four-bar analysis says."""
import math

import numpy as np
import pytest

from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from sim_bridge.physics.fourbar import balance, loop

STRAIN = 0.04                       # the follower scenario's
TOL_SHAPE = 1e-9                    # [l0] geometry of the loop
# The engine's arms are springs (k l0^2/B = 1000): at F = 1 N they stretch or shorten by up to
# 2 F / k = 0.0075 l0; with 100x stiffer arms at 10 N by 0.0075 l0 again.
TOL_ENGINE_REST = 0.015             # [l0] engine rest shape vs the rigid-arm rest point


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
