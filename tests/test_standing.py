"""The rigid-arm standing-chain model (sim_bridge/physics/standing.py) against the engine, on the walker.

The model is the second implementation of the walker's physics (README Known gaps, report
walker_lean_stability.png): its equations are checked by energy conservation, its lean against the
engine's (which must converge to it as the engine's arms stiffen), and the ko at which its lean
turns unstable against where the engine's lean stops being a rest state.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from oddchain_nodes.core.scenario import load
from sim_bridge.physics import ChainEngine, ParameterError
from sim_bridge.physics.standing import StandingChain, onset, stability_scan
from sim_bridge.torque_law import chain_torques

PAPER_KO = 0.00846            # [N m/rad], Methods "Walking experiments"
TOL_ENERGY = 1e-7             # drift over 5 s / the largest kinetic energy (DOP853, rtol 1e-11)
# Bond compliance: the engine's arms stretch ~0.5 % at k l0^2/B = 1000, which moves its lean by
# ~0.025 rad; ten times stiffer arms must bring it ten times closer (first order in 1/k).
STIFF_BONDS_FACTOR = 10.0
TOL_STIFF_LEAN = 0.005        # [rad], engine with k l0^2/B = 1e4 vs the rigid model
TOL_CONVERGENCE = 0.2         # gap(1e4) / gap(1e3): ~1/10 expected


def _walker(**overrides):
    return load('walker', {k: str(v) for k, v in dict(dict(tilt=0.1), **overrides).items()}).chain


def _run(p, seconds, enabled=None):
    """The engine as the scenario runs it (torques held over each 10 ms tick); hinge 3's angle."""
    eng = ChainEngine(p)
    d = 1e-3 * eng._nrm
    eng.kick(3, 'displacement', d[0], d[1])
    trace = []
    for _ in range(int(round(seconds / p.control_period))):
        tq, _ = chain_torques(list(eng.dtheta()), list(eng.has_hinge), p.ko, p.tau_max, 0.0, enabled)
        eng.step(np.array(tq))
        trace.append(eng.dtheta()[3])
    return eng, np.array(trace)


@pytest.fixture(scope='module')
def paper_lean():
    """(params, the engine's lean after 60 s) at the paper's ko: run once for the tests that start from it."""
    p = _walker(ko=PAPER_KO)
    eng, _ = _run(p, 60.0)
    return p, eng.dtheta()


def test_equations_of_motion_conserve_energy_without_damping_friction_and_motors():
    p = _walker(ko=0, hinge_damping=0, friction_coefficient=0)
    m = StandingChain(p)
    dth, res = m.equilibrium([0.0, 0.1, -0.2, 0.4, 0.8, 0.0])
    assert res < 1e-12
    nq = m.n_arms + 1
    s0 = np.concatenate([[0.0], m.alpha_of(dth) + 0.05 * np.sin(np.arange(m.n_arms)), np.zeros(nq)])
    s0[nq] = 0.02                                           # the rail moving too
    sol = solve_ivp(lambda t, s: m.rhs(s), (0.0, 5.0), s0, method='DOP853', rtol=1e-11, atol=1e-13,
                    dense_output=True)
    assert sol.success
    states = [sol.sol(t) for t in np.linspace(0.0, 5.0, 101)]
    e = np.array([m.energy(s) for s in states])
    kinetic = e - [m.energy(np.concatenate([s[:nq], np.zeros(nq)])) for s in states]
    assert np.ptp([m.dtheta_of(s[1:nq])[4] for s in states]) > 0.05       # it really moved
    assert np.ptp(e) <= TOL_ENERGY * kinetic.max(), (np.ptp(e), kinetic.max())


@pytest.mark.parametrize('disabled', [(), (2,)])
def test_the_engines_lean_converges_to_the_rigid_arm_equilibrium(disabled):
    gaps = []
    enabled = [i not in disabled for i in range(6)]
    for k_factor in (1.0, STIFF_BONDS_FACTOR):
        p = _walker(ko=PAPER_KO)
        p = p.replace(bond_stiffness=k_factor * p.k_bond)
        eng, trace = _run(p, 60.0, enabled)
        assert np.ptp(trace[-1000:]) < 1e-4                  # at rest: the static lean
        dth, res = StandingChain(p, enabled).equilibrium(eng.dtheta())
        assert res < 1e-12
        gaps.append(float(np.abs(dth - eng.dtheta()).max()))
    assert gaps[1] < TOL_STIFF_LEAN and gaps[1] < TOL_CONVERGENCE * gaps[0], gaps
    assert abs(eng.dtheta()[4]) > 1.0                        # the last arm folded: the lean of the README


def test_the_passive_lean_is_stable_and_the_paper_ko_lean_too(paper_lean):
    p, lean = paper_lean
    m = StandingChain(p)
    for ko in (0.0, PAPER_KO):
        dth, res = m.equilibrium(lean, ko)
        assert res < 1e-12
        w = m.eigenvalues(dth, ko)
        assert len(w) == 2 * (m.n_arms + 1) - 1             # one neutral mode left out: the rail
        assert w[0].real < -0.1, (ko, w[:3])


def test_the_lean_turns_unstable_where_the_engine_stops_resting(paper_lean):
    """Rigid model: the lean loses its stability at ko_c (Hopf). Engine: 3 mN m/rad below it a
    perturbation of the lean dies out; 2 mN m/rad above it the chain keeps stepping."""
    p, lean = paper_lean
    rows = stability_scan(p, np.arange(PAPER_KO, 0.0301, 0.0005), lean)
    assert all(r.converged for r in rows)
    ko_c, omega = onset(rows)
    assert 0.016 < ko_c < 0.021 and omega > 0.5, (ko_c, omega)
    _, below = _run(_walker(ko=0.016), 80.0)
    assert np.ptp(below[6000:]) < 0.5 * np.ptp(below[4000:6000]), (np.ptp(below[4000:6000]), np.ptp(below[6000:]))
    _, above = _run(_walker(ko=0.021), 80.0)
    assert np.ptp(above[6000:]) > 0.2 and abs(np.ptp(above[6000:]) / np.ptp(above[4000:6000]) - 1) < 0.1


@pytest.mark.parametrize('name, overrides, field', [
    ('crawler', {}, 'left_end/right_end'),
    ('walker', {'mass': '0'}, 'mass'),
    ('walker', {'slide_end': ''}, 'slide_end'),
    ('walker', {'theta0': '3.0'}, 'theta0'),
])
def test_setups_outside_its_scope_are_refused_by_field(name, overrides, field):
    with pytest.raises(ParameterError, match=field):
        StandingChain(load(name, overrides).chain)


def test_stability_command_finds_the_lean_and_its_onset(tmp_path):
    from conftest import oddchain
    import json
    png = tmp_path / 'lean.png'
    r = oddchain('stability', 'walker', '--set', f'ko={PAPER_KO}', '--ko-range', '0.008', '0.025', '0.001',
                 '--plot', str(png), '--json', timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['equilibrium_found'] and out['stable'] and abs(out['start']['dtheta_rad'][4]) > 1.0
    assert len(out['rows']) == 18 + 1 and all(row['converged'] for row in out['rows'])   # grid + start
    assert 0.016 < out['onset_ko_nm_per_rad'] < 0.021
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize('args, words', [
    (('crawler',), 'left_end/right_end'),
    (('walker', '--ko-range', '0.01', '0.005', '0.001'), '--ko-range'),
    (('walker', '--settle', '0'), '--settle'),
])
def test_stability_command_refuses_bad_input_by_name(args, words):
    from conftest import oddchain
    r = oddchain('stability', *args, timeout=120)
    assert r.returncode == 1 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
