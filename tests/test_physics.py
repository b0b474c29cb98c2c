"""Validation of the discrete odd chain against the paper's theory (tolerances named, never loosened).

Paper references: Methods Sec. 2 (odd von Mises truss: Jacobian J, CEP at ko_c/B = 1/(2 sqrt 5)),
main text eq. (3) / SI eq. DispersionSI (one-way waves), SI Sec. 4 (discrete model).
"""
import math

import numpy as np
import pytest

from conftest import on_both_cores
from sim_bridge.physics import ChainEngine, ChainParams, ParameterError, SimulationDiverged, SingularDynamics
from sim_bridge.torque_law import chain_torques, odd_torque

B, GAMMA, L0 = 20e-3, 0.4e-3, 0.075        # silicone hinge (Fig. 3)
TOL_ENERGY = 1e-6                          # relative energy balance (issue 3)
TOL_EULER = 0.05                           # Euler threshold vs the truss Jacobian
TOL_DISPERSION = 0.03                      # measured lambda(q) vs the discrete dispersion
TOL_KO_C = 0.05                            # ko_c/B vs 1/(2 sqrt 5)
EXPONENT, EXPONENT_TOL = 0.5, 0.1          # omega ~ (ko - ko_c)^0.5


def truss(**kw) -> ChainParams:
    base = dict(n_vertices=4, hinge_stiffness=B, hinge_damping=GAMMA, left_end='clamped', right_end='clamped',
                clamp_anchor=True, strain=0.04, tau_max=10.0, substrate_friction=0.01 * GAMMA / L0, rtol=1e-6)
    base.update(kw)
    return ChainParams(**base)


def linear_law(ko: float, n: int):
    """The odd torque law without saturation, with its Jacobian (continuous-torque validation mode)."""
    jac = np.zeros((n, n))
    for i in range(n):
        if i + 1 < n:
            jac[i, i + 1] = ko
        if i > 0:
            jac[i, i - 1] = -ko

    def law(d):
        t = np.zeros(n)
        t[:-1] += ko * d[1:]
        t[1:] -= ko * d[:-1]
        return t, jac
    return law


# --------------------------------------------------------------------------- torque law
def test_torque_law_sign_saturation_and_end_rules():
    assert odd_torque(0.1, 0.0, 0.3, ko=2.0, tau_max=1.0) == (pytest.approx(0.4), False)
    assert odd_torque(-1.0, 0.0, 1.0, ko=2.0, tau_max=1.0) == (1.0, True)
    assert odd_torque(0.0, 0.2, 0.0, ko=0.0, tau_max=1.0, digital_stiffness=2.0)[0] == pytest.approx(0.4)
    assert odd_torque(0.1, 0.0, 0.3, ko=2.0, tau_max=1.0, enabled=False) == (0.0, False)
    tq, _ = chain_torques([0.5, 0.1, 0.2, 0.5], [False, True, True, False], 1.0, 10.0)
    # paper Methods "Buckled chain": tau_1 = 0, tau_2 = ko dtheta_3, tau_{N-1} = -ko dtheta_{N-2}, tau_N = 0
    assert tq == [0.0, pytest.approx(0.2), pytest.approx(-0.1), 0.0]


# --------------------------------------------------------------------------- energetics
def test_energy_balance_passive_chain():
    """ko = 0: no power input, and E(0) - E(T) equals the integral of Gamma dtheta_dot^2 + beta v^2."""
    p = truss(strain=0.04, ko=0.0, rtol=1e-9, control_period=0.0005)
    eng = ChainEngine(p)
    eng.kick(1, 'displacement', 0.0, 2e-3)
    eng.step(np.zeros(4), duration=0.01)       # the kick's fast initial transient, not resolved by the samples
    e0 = eng.energy()
    n = 400                                  # 0.2 s = 10 Gamma/B, Simpson on n intervals
    rates = []
    for i in range(n + 1):
        diss, power_in = eng.rates()
        assert power_in == 0.0
        rates.append(diss)
        if i < n:
            eng.step(np.zeros(4))
    rates = np.array(rates)
    h = p.control_period
    integral = h / 3 * (rates[0] + rates[-1] + 4 * rates[1:-1:2].sum() + 2 * rates[2:-1:2].sum())
    de = e0 - eng.energy()
    assert de > 0
    assert abs(de - integral) / de < TOL_ENERGY, (de, integral)


def test_motor_does_work_when_odd():
    eng = ChainEngine(truss(ko=0.3 * B))
    eng.kick(1, 'displacement', 0.0, 1e-3)
    tq, _ = chain_torques(list(eng.dtheta()), eng.has_hinge, 0.3 * B, 10.0)
    eng.motor = np.array(tq)
    assert eng.rates()[1] != 0.0


# --------------------------------------------------------------------------- Euler buckling
def _growth_rate_of_theta_s(strain: float) -> float:
    p = truss(strain=0.0, ko=0.0, rtol=1e-8)
    eng = ChainEngine(p)
    eng.set_strain(strain)
    # relax the bonds of the straight compressed chain, then seed a tiny symmetric deflection
    for _ in range(20):
        eng.step(np.zeros(4), duration=1e-3)
    eng.kick(1, 'displacement', 0.0, 1e-7, project=False)
    eng.kick(2, 'displacement', 0.0, 1e-7, project=False)
    tau = p.time_unit
    s = []
    ts = []
    for _ in range(40):
        eng.step(np.zeros(4), duration=0.05 * tau)
        d = eng.dtheta()
        s.append(abs(d[0] + d[3]) / 2)
        ts.append(eng.t)
    s, ts = np.log(np.array(s[10:])), np.array(ts[10:])
    return float(np.polyfit(ts, s, 1)[0]) * tau


def test_euler_buckling_threshold_of_compressed_chain():
    """Passive truss: theta_S grows above, decays below strain_c = 18/k (truss Jacobian J_11 = 0)."""
    k_truss = 1000.0 * 9                   # k l^2 / B with l = 3 l0
    expected = 18.0 / k_truss
    strains = np.array([0.5, 0.8, 1.2, 1.5]) * expected
    rates = np.array([_growth_rate_of_theta_s(s) for s in strains])
    assert rates[0] < 0 < rates[-1]
    # J_11 = strain k / 18 - 1 is linear in strain: the zero of the measured rates is the threshold
    slope, intercept = np.polyfit(strains, rates, 1)
    measured = -intercept / slope
    assert abs(measured - expected) / expected < TOL_EULER, (measured, expected)


# --------------------------------------------------------------------------- dispersion, eq. (3)
def _packet_lambda(ko: float, qa: float) -> complex:
    n = 64
    beta = GAMMA_A / L0
    p = ChainParams(n_vertices=n, hinge_stiffness=B_A, hinge_damping=GAMMA_A, substrate_friction=beta,
                    tau_max=10.0, rtol=1e-7, control_period=0.01)
    eng = ChainEngine(p, motor_law=linear_law(ko, n))
    j = np.arange(n)
    sigma, j0, amp = 8.0, n / 2, 1e-6
    y0 = amp * np.exp(-(j - j0) ** 2 / (2 * sigma ** 2)) * np.cos(qa * j)
    for i in range(n):
        eng.kick(i, 'displacement', 0.0, float(y0[i]), project=False)
    window = np.exp(-(j - j0) ** 2 / (2 * sigma ** 2))

    def amplitude():
        y = eng.positions()[:, 1]
        return np.sum(window * y * np.exp(-1j * qa * j))
    c0 = amplitude()
    t = 0.3
    eng.step(None, duration=t)
    return np.log(amplitude() / c0) / t


B_A, GAMMA_A = 8.78e-3, 22.04e-3           # Agilus 6 mm, the wave experiment (Fig. 2)


def discrete_dispersion(ko: float, qa: float) -> complex:
    """lambda(q) of the linearised discrete chain; -> paper eq. (3) with A ~ B l0, zeta ~ ko l0^2."""
    s = 4 * math.sin(qa / 2) ** 2
    beta = GAMMA_A / L0
    return -(s * s / L0 ** 2) * (B_A + 2j * ko * math.sin(qa)) / (beta + GAMMA_A * s * s / L0 ** 2)


@pytest.mark.parametrize('ko_over_b', [+3.9, -3.9])     # ko = 34 mN m/rad (paper's wave experiment)
def test_waves_decay_and_travel_one_way(ko_over_b):
    qa = 2 * math.pi / 8
    ko = ko_over_b * B_A
    measured = _packet_lambda(ko, qa)
    theory = discrete_dispersion(ko, qa)
    assert measured.real < 0                                      # decays
    assert abs(measured - theory) / abs(theory) < TOL_DISPERSION, (measured, theory)
    # phase moves toward +index for ko > 0, -index for ko < 0 (Im lambda = -omega, y ~ e^{i(qx - omega t)})
    assert np.sign(-measured.imag) == np.sign(ko)


# --------------------------------------------------------------------------- odd von Mises truss
def _truss_state(ko_over_b: float, periods_time: float = 150.0):
    p = truss(ko=ko_over_b * B, rtol=1e-5)
    eng = ChainEngine(p, motor_law=linear_law(ko_over_b * B, 4))
    eng.kick(1, 'displacement', 0.0, 1e-5)
    tau = p.time_unit
    dt = 0.25 * tau
    n = int(periods_time / 0.25)
    s = np.empty(n)
    for i in range(n):
        eng.step(None, duration=dt)
        d = eng.dtheta()
        s[i] = 0.5 * (d[0] + d[3])
    late = s[n // 3:]
    crossings = int(np.sum(np.diff(np.sign(late)) != 0))
    snapping = crossings >= 2
    omega = 0.0
    if snapping:
        idx = np.flatnonzero(np.diff(np.sign(late)) > 0)
        if len(idx) >= 2:
            omega = 2 * math.pi / (np.mean(np.diff(idx)) * dt) * tau      # in units of B/Gamma
    return snapping, omega


def _truss_omega(ko_over_b: float) -> float:
    return _truss_state(ko_over_b, periods_time=400.0)[1]


@pytest.mark.slow
def test_truss_static_below_and_snapping_above_threshold_near_cep_value():
    lo, hi = 0.15, 0.35
    assert not _truss_state(lo)[0]
    assert _truss_state(hi)[0]
    while hi - lo > 0.002:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _truss_state(mid)[0] else (mid, hi)
    ko_c = 0.5 * (lo + hi)
    theory = 1 / (2 * math.sqrt(5))
    assert abs(ko_c - theory) / theory < TOL_KO_C, ko_c
    # snapping frequency ~ (ko - ko_c)^(1/2)
    deltas = np.array([0.01, 0.02, 0.04, 0.08])
    omegas = np.array(on_both_cores(_truss_omega, [ko_c + d for d in deltas]))     # 4 runs of ~6 s each
    assert np.all(omegas > 0)
    exponent = np.polyfit(np.log(deltas), np.log(omegas), 1)[0]
    assert abs(exponent - EXPONENT) < EXPONENT_TOL, (ko_c, exponent, omegas)


# --------------------------------------------------------------------------- robustness
def test_singular_overdamped_free_chain_is_refused():
    eng = ChainEngine(ChainParams(n_vertices=5, hinge_stiffness=B, hinge_damping=GAMMA))
    eng.kick(2, 'displacement', 0.0, 1e-3)
    with pytest.raises(SingularDynamics, match='substrate_friction'):
        eng.step(np.zeros(5))


def test_non_finite_state_stops_with_time_and_vertex():
    eng = ChainEngine(truss())
    eng.step(np.zeros(4))
    eng.q[0] = math.nan
    with pytest.raises(SimulationDiverged) as err:
        eng.step(np.zeros(4))
    assert 'vertex 1' in str(err.value) and 't = 0.01' in str(err.value)


def test_stiff_bonds_need_no_microscopic_steps():
    """k l0^2/B = 1e4, inertial: one 10 ms tick takes a handful of steps, not thousands."""
    p = ChainParams(n_vertices=12, hinge_stiffness=8.78e-3, hinge_damping=22.04e-3, mass=0.2,
                    bond_stiffness=1e4 * 8.78e-3 / L0 ** 2, left_end='clamped', right_end='clamped', strain=0.05,
                    ko=0.5 * 8.78e-3, rtol=1e-5)
    eng = ChainEngine(p)
    eng.kick(5, 'displacement', 0.0, 1e-3)
    for _ in range(100):
        tq, _ = chain_torques(list(eng.dtheta()), eng.has_hinge, p.ko, p.tau_max)
        eng.step(tq)
    assert eng.stats.steps / 100 < 20, eng.stats


# --------------------------------------------------------------------------- integrator and compiled path
TOL_JACOBIAN = 1e-7           # analytic Jacobian vs central differences, relative to its largest entry
TOL_BACKENDS_SMOOTH = 1e-9    # numba vs numpy [rad]: the same steps, only rounding differs
TOL_BACKENDS_CONTACT = 1e-6   # with contact kinks the accepted step sequences may differ (rtol 1e-5)
ORDER, ORDER_TOL = 4.0, 0.4   # Shampine's ROS4


def _inertial(n=8, **kw) -> ChainParams:
    base = dict(n_vertices=n, hinge_stiffness=8.78e-3, hinge_damping=22.04e-3, mass=0.2, left_end='clamped',
                right_end='clamped', clamp_anchor=True, strain=0.05, ko=0.010, rtol=1e-5)
    base.update(kw)
    return ChainParams(**base)


BACKEND_CASES = {
    'overdamped truss': (truss(ko=0.3 * B, tau_max=12e-3, substrate_friction=0.0, rtol=1e-4), TOL_BACKENDS_SMOOTH),
    'inertial clamped': (_inertial(), TOL_BACKENDS_SMOOTH),
    'brace': (_inertial(brace=True), TOL_BACKENDS_SMOOTH),
    'sliding clamp': (_inertial(slide_end='right'), TOL_BACKENDS_SMOOTH),
    'sliding clamp with rail friction': (_inertial(slide_end='right', slide_friction=0.05, stick_velocity=1e-4),
                                         TOL_BACKENDS_SMOOTH),
    'ground, gravity (inertial)': (_inertial(ground=True, ground_y=1e-3, gravity=9.81, left_end='free',
                                             right_end='free', strain=0.0), TOL_BACKENDS_CONTACT),
    'ground (overdamped)': (_inertial(ground=True, ground_y=1e-3, mass=0.0, substrate_friction=0.01,
                                      left_end='free', right_end='free', strain=0.0), TOL_BACKENDS_CONTACT),
    'obstacle': (_inertial(obstacles=[(0.2, 0.05, 0.03)]), TOL_BACKENDS_CONTACT),
    'standing, sliding clamp, tilted, lowered': (_inertial(
        n=6, left_end='clamped', right_end='free', slide_end='left', chain_direction=(0.0, -1.0), tilt=0.1,
        origin=(0.0, 0.5), ground=True, ground_strain=0.2, ground_ramp=0.5, gravity=0.5, strain=0.0,
        friction_coefficient=1.0, ko=0.03), TOL_BACKENDS_CONTACT),
    'standing in a granular bed (external forces)': (_inertial(
        n=6, left_end='clamped', right_end='free', chain_direction=(0.0, -1.0), origin=(0.0, 0.44), ground=True,
        ground_y=0.0, gravity=0.5, strain=0.0, bed_beads=200, bed_settle=0.3, lower_by=0.05, lower_time=0.5,
        ko=0.04), TOL_BACKENDS_CONTACT),
}


@pytest.mark.parametrize('case', list(BACKEND_CASES))
def test_compiled_kernels_match_numpy_reference(case):
    p, tol = BACKEND_CASES[case]
    engines = [ChainEngine(p, backend='numpy'), ChainEngine(p, backend='numba')]
    assert engines[1].backend == 'numba'
    vertex = 1 if p.n_vertices == 4 else 3
    for e in engines:
        e.kick(vertex, 'displacement', 0.0, 2e-3)
    worst = 0.0
    for _ in range(100):
        for e in engines:
            tq, _ = chain_torques(list(e.dtheta()), e.has_hinge, p.ko, p.tau_max)
            e.step(tq)
        worst = max(worst, float(np.max(np.abs(engines[0].angles() - engines[1].angles()))))
    assert np.all(np.isfinite(engines[1].angles()))
    assert worst < tol, (case, worst)


@pytest.mark.parametrize('params', [_inertial(), truss(ko=0.3 * B, substrate_friction=0.0),
                                    truss(ko=0.0, substrate_friction=0.05, follower_force=0.02,
                                          left_end='pinned', right_end='pinned', clamp_anchor=False),
                                    _inertial(follower_force=-0.05),
                                    _inertial(slide_end='right', slide_friction=0.05, stick_velocity=1e-4)],
                         ids=['inertial', 'overdamped', 'follower overdamped', 'follower inertial', 'rail friction'])
def test_analytic_jacobian_matches_finite_differences(params):
    eng = ChainEngine(params, backend='numpy')
    eng.kick(1, 'displacement', 0.0, 1e-3)
    eng.motor = np.where(eng.has_hinge, 3e-3, 0.0)
    y = eng._y() + np.random.default_rng(1).normal(size=len(eng._y())) * 1e-4
    _, A = eng._rhs(y, True)
    eps = 1e-7
    num = np.empty_like(A)
    for i in range(len(y)):
        d = np.zeros(len(y))
        d[i] = eps
        num[:, i] = (eng._rhs(y + d, False)[0] - eng._rhs(y - d, False)[0]) / (2 * eps)
    assert np.max(np.abs(A - num)) / np.max(np.abs(num)) < TOL_JACOBIAN


def test_integrator_is_fourth_order():
    """Fixed steps over two ticks: the error falls as h^4 (slope of log error vs log h).

    Order is an asymptotic property: the steps are small against the arm mode (h omega < 0.2);
    at h = 5 ms the stiff arm transient still lowers the observed slope (3.5)."""
    p = _inertial(n=6)
    eng = ChainEngine(p, backend='numpy')
    eng.kick(2, 'displacement', 0.0, 2e-3)
    eng.motor = np.where(eng.has_hinge, 4e-3, 0.0)
    y0 = eng._y()
    scale = np.ones(len(y0))

    def solve(steps):
        y, h = y0.copy(), 0.02 / steps
        for _ in range(steps):
            y, _ = eng._ros4_step(y, h, np.eye(len(y)), scale)
        return y

    ref = solve(1024)
    hs, errs = [], []
    for steps in (16, 32, 64):
        hs.append(0.02 / steps)
        errs.append(float(np.max(np.abs(solve(steps) - ref))))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(slope - ORDER) < ORDER_TOL, (slope, errs)


# --------------------------------------------------------------------------- standing chains (walker, digger)
def _standing(**kw) -> ChainParams:
    base = dict(n_vertices=6, hinge_stiffness=3.9e-3, hinge_damping=7.38e-3, mass=0.2, left_end='clamped',
                right_end='free', chain_direction=(0.0, -1.0), origin=(0.0, 0.5), ground=True,
                ground_strain=0.23, gravity=0.5, rtol=1e-5)
    base.update(kw)
    return ChainParams(**base)


@pytest.mark.parametrize('tilt', [0.0, 0.2])
def test_standing_chain_starts_buckled_with_its_foot_pushed_in(tilt):
    p = _standing(tilt=tilt)
    eng = ChainEngine(p)
    X = eng.positions()
    d = np.array([np.sin(tilt), -np.cos(tilt)])          # chain_direction (0, -1) turned by tilt
    dl = 0.23 * 5 * p.arm_length
    assert np.allclose(eng._dir, d)
    assert (X[-1] - X[0]) @ d == pytest.approx(5 * p.arm_length - dl, abs=1e-3 * p.arm_length)
    assert eng.ground_y == pytest.approx(X[-1, 1], abs=1e-3 * p.arm_length)
    assert np.allclose(np.linalg.norm(np.diff(X, axis=0), axis=1), p.arm_length, rtol=1e-3)


def test_lowered_standing_chain_starts_straight_and_ends_compressed():
    p = _standing(ground_ramp=0.5, tilt=0.1)          # a tilted column buckles without a kick
    eng = ChainEngine(p)
    X0 = eng.positions()
    assert np.max(np.abs(eng.dtheta())) < 1e-9                        # straight
    assert X0[-1, 1] == pytest.approx(eng.ground_y, abs=1e-9)          # the foot touches the ground
    for _ in range(100):
        eng.step(np.zeros(p.n_vertices))
    top = eng.positions()[0]
    dl = 0.23 * 5 * p.arm_length
    assert top[1] == pytest.approx(X0[0, 1] - dl * math.cos(0.1), abs=1e-9)   # lowered by dl along the chain
    assert np.max(np.abs(eng.dtheta())) > 0.1                          # and buckled


def test_standing_chain_parameters_are_checked():
    with pytest.raises(ParameterError, match='ground_strain.*exactly one free end'):
        _standing(right_end='pinned').validate()
    with pytest.raises(ParameterError, match='ground_strain.*needs ground'):
        _standing(ground=False).validate()
    with pytest.raises(ParameterError, match='ground_strain.*point down'):
        _standing(chain_direction=(0.0, 1.0)).validate()
    with pytest.raises(ParameterError, match='tilt'):
        _standing(tilt=2.0).validate()
    with pytest.raises(ParameterError, match='ground_ramp.*ground_strain'):
        _standing(ground_strain=0.0, ground_ramp=1.0).validate()


# --------------------------------------------------------------------------- granular bed (digger)
def test_granular_bed_settles_inside_its_box_without_overlaps():
    from sim_bridge.physics.granular import GranularBed
    bed = GranularBed(beads=300, radius=4e-3, mass=1.5e-3, stiffness=200.0, drag=0.02, width=0.3, centre_x=0.0,
                      ground_y=0.0, gravity=(0.0, -0.5), chain_radius=0.01, substeps=20)
    bed.settle(5.0, np.array([-2.0, 10.0]), 0.01)
    p, r = bed.pos, bed.r
    assert np.all(p[:, 0] > -0.15 - 0.1 * r) and np.all(p[:, 0] < 0.15 + 0.1 * r)
    assert np.all(p[:, 1] > 0.9 * r)
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p))
    assert d.min() > 2 * r * 0.98                     # overlaps below 2 % of a diameter at rest
    assert float(np.max(np.linalg.norm(bed.vel, axis=1))) < 1e-4   # at rest [m/s]
    assert bed.displaced() == 0


def test_chain_pushed_into_the_bed_digs_a_hole_and_feels_the_beads():
    p = ChainParams(n_vertices=6, hinge_stiffness=3.9e-3, hinge_damping=7.38e-3, mass=0.2, left_end='clamped',
                    right_end='free', chain_direction=(0.0, -1.0), origin=(0.0, 0.44), ground=True, ground_y=0.0,
                    gravity=0.5, bed_beads=300, lower_by=0.08, lower_time=4.0, rtol=1e-5)
    eng = ChainEngine(p)
    bed = eng.bed
    surface = bed.surface_y()
    pushed = 0.0
    for _ in range(500):
        eng.step(np.zeros(6))
        pushed = max(pushed, float(np.max(np.abs(eng.f_ext))))
    assert pushed > 1e-3                               # the beads push back on the chain [N]
    assert bed.displaced() > 10
    assert bed.hole_width(np.array([0.5 * surface])) > 2 * p.chain_radius   # at least the arm's thickness


@pytest.mark.parametrize('surface', ['ground', 'arm'])
@pytest.mark.parametrize('mu', [0.0, 0.25, 0.5])
def test_a_bead_sliding_on_a_frictional_surface_stops_after_v0_squared_over_2_mu_g(mu, surface):
    """bead_friction: Coulomb friction mu m g on the ground, or on a chain arm (which then feels it);
    no table drag here. Frictionless, the bead slides on."""
    from sim_bridge.physics.granular import GranularBed
    g, v0, m, tick = 0.5, 0.05, 1.5e-3, 0.01
    bed = GranularBed(beads=1, radius=4e-3, mass=m, stiffness=200.0, drag=0.0, width=0.6, centre_x=0.0,
                      ground_y=0.0, gravity=(0.0, -g), chain_radius=0.01, substeps=20, friction=mu)
    if surface == 'ground':
        arm = np.array([[-5.0, 10.0], [-5.0, 10.1]])          # far away
    else:
        arm = np.array([[-0.25, 0.1], [0.25, 0.1]])           # a still arm 10 cm above the ground
        bed.pos[0] = (0.0, 0.1 + bed.r + bed.rc)
    still = np.zeros_like(arm)
    for _ in range(100):                                       # settle on it, 1 s
        bed.step(arm, still, tick)
    x0 = float(bed.pos[0, 0])
    bed.vel[0] = (v0, 0.0)
    impulse = np.zeros(2)
    for _ in range(100):                                       # 1 s
        impulse += bed.step(arm, still, tick).sum(axis=0) * tick
    travel = float(bed.pos[0, 0]) - x0
    if mu == 0:
        assert travel == pytest.approx(v0 * 1.0, rel=1e-3)    # nothing slows it
    else:
        assert travel == pytest.approx(v0 ** 2 / (2 * mu * g), rel=0.05)
        assert abs(bed.vel[0, 0]) < 1e-4
    if surface == 'arm':                                       # the arm took the bead's momentum along it
        assert impulse[0] == pytest.approx(m * (v0 - bed.vel[0, 0]), rel=1e-6, abs=1e-12)


def test_frictional_beads_conserve_momentum_and_lose_sliding_speed_in_an_oblique_hit():
    """Bead-bead friction: equal and opposite (momentum kept), and it slows the sliding at the contact
    (the frictionless hit keeps the tangential relative speed)."""
    from sim_bridge.physics.granular import GranularBed

    def hit(mu):
        bed = GranularBed(beads=2, radius=4e-3, mass=1.5e-3, stiffness=200.0, drag=0.0, width=0.6, centre_x=0.0,
                          ground_y=0.0, gravity=(0.0, 0.0), chain_radius=0.01, substeps=20, friction=mu)
        bed.pos[:] = [(0.0, 0.1), (-0.03, 0.1 + 0.8 * 2 * bed.r)]    # bead 1 comes in from the left, offset
        bed.vel[:] = [(0.0, 0.0), (0.2, 0.0)]
        far = np.array([[-5.0, 10.0], [-5.0, 10.1]])
        for _ in range(40):
            bed.step(far, np.zeros_like(far), 0.005)
        tangent = np.array([-0.8, -0.6])        # at the impact the normal is (-0.6, 0.8): offset 0.8 diameters
        return bed.vel.sum(axis=0), abs((bed.vel[1] - bed.vel[0]) @ tangent)
    p0, slide0 = hit(0.0)
    p1, slide1 = hit(0.5)
    for p in (p0, p1):
        assert p == pytest.approx([0.2, 0.0], abs=1e-12)        # total momentum / m
    assert slide0 == pytest.approx(0.2 * 0.8, rel=0.05)         # frictionless: the sliding speed is kept
    assert slide1 < 0.7 * slide0




def test_granular_bed_parameters_are_checked():
    base = dict(n_vertices=6, left_end='clamped', right_end='free', chain_direction=(0.0, -1.0), ground=True,
                bed_beads=10)
    with pytest.raises(ParameterError, match='bed_beads.*needs ground'):
        ChainParams(**dict(base, ground=False)).validate()
    with pytest.raises(ParameterError, match='bed_substeps.*unstable'):
        ChainParams(**dict(base, bed_substeps=1)).validate()
    with pytest.raises(ParameterError, match='bead_radius'):
        ChainParams(**dict(base, bead_radius=-1.0)).validate()
    with pytest.raises(ParameterError, match='bead_friction = -0.1 is not allowed: must be >= 0'):
        ChainParams(**dict(base, bead_friction=-0.1)).validate()


def _rail_travel(push: float, slide_friction: float) -> float:
    """How far [m] a sliding clamp travels in 0.5 s under a constant push along its rail."""
    p = _inertial(n=4, left_end='free', slide_end='right', slide_friction=slide_friction, stick_velocity=1e-5,
                  strain=0.0, ko=0.0)
    eng = ChainEngine(p)
    clamp = [eng.vertex_node[-2], eng.vertex_node[-1]]
    start = eng.positions()[-1, 0]
    for _ in range(50):
        eng.f_ext[:] = 0.0
        for i in clamp:
            eng.f_ext[2 * i] = push / len(clamp)
        eng.step(np.zeros(p.n_vertices))
    return float(eng.positions()[-1, 0] - start)


def test_rail_friction_holds_the_clamp_below_its_force_and_lets_it_slide_above():
    free = _rail_travel(0.05, 0.0)
    held = _rail_travel(0.05, 0.1)            # push below the friction force: sticks
    sliding = _rail_travel(0.3, 0.1)          # 0.2 N net: slides
    assert free > 5e-3
    assert abs(held) < 1e-3 * free
    assert sliding > 0.5 * _rail_travel(0.2, 0.0)


@pytest.mark.parametrize('kw, field', [(dict(slide_friction=0.1), 'slide_friction'),
                                       (dict(slide_end='right', slide_friction=-0.1), 'slide_friction'),
                                       (dict(slide_end='right', slide_friction=0.1, mass=0.0,
                                             substrate_friction=0.1), 'slide_friction')])
def test_rail_friction_is_refused_without_a_slide_negative_or_overdamped(kw, field):
    with pytest.raises(ParameterError, match=field):
        _inertial(**kw).validate()


def test_singular_dynamics_are_found_before_the_first_step():
    """check_dynamics raises where the first step would (a distributed run calls it before it starts any
    process), and passes a chain that can move."""
    free = ChainEngine(ChainParams(n_vertices=5, hinge_stiffness=B, hinge_damping=GAMMA))
    with pytest.raises(SingularDynamics, match='substrate_friction'):
        free.check_dynamics()
    ChainEngine(ChainParams(n_vertices=5, hinge_stiffness=B, hinge_damping=GAMMA, substrate_friction=0.1)).check_dynamics()
    ChainEngine(ChainParams(n_vertices=5, hinge_stiffness=B, hinge_damping=GAMMA, mass=0.2)).check_dynamics()
    ChainEngine(truss()).check_dynamics()
