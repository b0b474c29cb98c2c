"""Parameters of the discrete odd chain, in SI units, with the paper's material presets.

Every field is validated before a run (:func:`ChainParams.validate`): a bad value raises
:class:`ParameterError` whose message names the field, the value and the allowed range.
Non-dimensional groups of SI Sec. "Non-dimensionalisation" are available as properties.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

#: Hinge materials calibrated in the paper (Methods "Experimental protocol"):
#: hinge stiffness B [N m/rad] and hinge damping Gamma [N m s/rad].
MATERIALS: dict[str, dict[str, float]] = {
    'silicone': {'hinge_stiffness': 20e-3, 'hinge_damping': 0.4e-3},
    'agilus-3mm': {'hinge_stiffness': 3.90e-3, 'hinge_damping': 7.38e-3},
    'agilus-6mm': {'hinge_stiffness': 8.78e-3, 'hinge_damping': 22.04e-3},
    # Purely digital stiffness on the air table (Fig. 3e): Gamma is not calibrated in the paper
    # (dissipation by the air table); we use the silicone value as a stand-in, see README.
    'digital-6.8': {'hinge_stiffness': 6.8e-3, 'hinge_damping': 0.4e-3},
    'digital-8.5': {'hinge_stiffness': 8.5e-3, 'hinge_damping': 0.4e-3},
}

END_TYPES = ('free', 'pinned', 'clamped')


class ParameterError(ValueError):
    """A scenario or chain parameter is out of its allowed range."""


def _check(name: str, value: Any, ok: bool, allowed: str) -> None:
    if not ok:
        raise ParameterError(f'{name} = {value!r} is not allowed: {allowed}')


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} = {value!r} is not allowed: must be a finite number')
    _check(name, value, math.isfinite(v), 'must be a finite number')
    return v


def rest_direction(chain_direction, tilt: float = 0.0) -> tuple[float, float]:
    """Unit vector from vertex 0 to vertex N-1 at rest: ``chain_direction`` rotated by ``tilt`` [rad]
    counter-clockwise (also for a recording's parameters, which carry both)."""
    dx, dy = (float(c) for c in chain_direction)
    n = math.hypot(dx, dy)
    c, s = math.cos(tilt), math.sin(tilt)
    return ((c * dx - s * dy) / n, (s * dx + c * dy) / n)


@dataclass
class ChainParams:
    """Physical parameters of one chain (SI units).

    Per-hinge quantities (``hinge_stiffness``, ``hinge_damping``) may be a scalar or one value per
    vertex, so that defects can be modelled.
    """
    n_vertices: int = 4                       # N, number of motorised vertices
    arm_length: float = 0.075                 # l0 [m], rest length of one arm (bond)
    mass: float = 0.0                         # m [kg] per vertex; 0 = overdamped dynamics
    hinge_stiffness: float | Sequence[float] = 20e-3   # B [N m/rad]
    hinge_damping: float | Sequence[float] = 0.4e-3    # Gamma [N m s/rad]
    bond_stiffness: float = 0.0               # k [N/m]; 0 = 1000 B / l0^2 (k l0^2/B = 1000, paper SI)
    bond_damping: float = 0.0                 # [N s/m] dashpot along each arm; 0 = automatic (see bond_damping_value)
    substrate_friction: float = 0.0           # beta [N s/m], viscous drag on every vertex
    ko: float = 0.0                           # k^o [N m/rad], non-reciprocity of every motor
    digital_stiffness: float = 0.0            # B_d [N m/rad], digital stiffness of the motors
    tau_max: float = 12e-3                    # motor saturation [N m]
    theta0: float = math.pi                   # rest angle [rad] (flat = pi)
    gravity: float = 0.0                      # g_eff [m/s^2], in-plane effective gravity (tilted table)
    gravity_direction: tuple[float, float] = (0.0, -1.0)   # unit vector of g_eff in the table plane
    # Ground contact: a line y = ground_y; one-sided penalty normal force, regularised Coulomb friction.
    ground: bool = False
    ground_y: float = 0.0                     # [m]
    contact_stiffness: float = 200.0          # [N/m], normal penalty stiffness
    friction_coefficient: float = 0.5         # mu, Coulomb friction of the vertex feet
    stick_velocity: float = 1e-3              # [m/s], regularisation of stick-slip: mu N tanh(v / v_stick)
    obstacles: list[tuple[float, float, float]] = field(default_factory=list)  # circles (x, y, r) [m]
    # Boundary conditions (see physics/boundary.py).
    left_end: str = 'free'                    # free | pinned | clamped
    right_end: str = 'free'                   # free | pinned | clamped
    clamp_anchor: bool = False                # clamped end vertex keeps a hinge measured against the clamp
    strain: float = 0.0                       # compression dl / span, span = bonds between the inner fixed vertices
    brace: bool = False                       # fixed vertices move together as one rigid brace (crawler)
    slide_end: str = ''                       # '' | left | right: that end's clamp slides along slide_direction
    slide_direction: tuple[float, float] = (1.0, 0.0)   # unit vector along the sliding clamp's rail
    # Coulomb friction of the sliding clamp on its rail [N]: -slide_friction tanh(v / stick_velocity)
    # along the rail (inertial runs). 0 = a frictionless rail.
    slide_friction: float = 0.0
    chain_direction: tuple[float, float] = (1.0, 0.0)  # direction from vertex 0 to vertex N-1 at rest
    tilt: float = 0.0                         # [rad] rotates chain_direction counter-clockwise (walker tilt phi)
    # A chain with one free end standing on the ground (walker, digger): the ground line is placed so
    # that the free end (the foot) is pushed in by dl = ground_strain x (n_vertices - 1) l0 along the
    # chain (the paper's dl / 5 l0 for 6 vertices); 0 = use ground_y as given.
    ground_strain: float = 0.0
    # With ground_strain: the chain starts straight with its foot on the ground and the fixed end is
    # lowered by dl at a constant rate over this time [s] (the paper drives the chain into the
    # substrate; a tilted chain then buckles toward its lean). 0 = start in the buckled shape.
    ground_ramp: float = 0.0
    # A standing chain (one free end) whose fixed end is driven toward the foot by lower_by [m] at a
    # constant speed over lower_time [s] from the start (the digger is pushed into its bed).
    lower_by: float = 0.0
    lower_time: float = 0.0                   # [s], the time over which the fixed end is lowered by lower_by
    # Follower forces (SI Sec. 5): a force of this magnitude [N] on every node but the first, along its
    # bond toward the previous node (> 0 pushes the chain tangentially from its far end).
    follower_force: float = 0.0
    # Granular bed (digger, physics/granular.py): beads in a box open at the top, on the ground line,
    # centred under the fixed end; 0 beads = no bed.
    bed_beads: int = 0
    bed_width: float = 0.30                   # [m], between the side walls
    bead_radius: float = 4e-3                 # [m]
    bead_mass: float = 1.5e-3                 # [kg] (paper: steel bearings of 1.5 g)
    bead_stiffness: float = 200.0             # [N/m], contact repulsion (beads, walls, chain)
    bead_drag: float = 0.02                   # [N s/m], rolling drag on the table
    bead_friction: float = 0.0                # mu of the beads' contacts (beads, walls, ground, chain); 0 = frictionless
    chain_radius: float = 0.01                # [m], half the thickness of the arms as the beads see them
    bed_substeps: int = 20                    # explicit bead steps per control tick
    bed_settle: float = 5.0                   # [s] the beads settle before the run (the loose lattice slides to a wall)
    bed_seed: int = 0                         # jitter of the initial packing
    origin: tuple[float, float] = (0.0, 0.0)  # position of vertex 0 [m]
    buckle_sign: float = 1.0                  # initial buckling to the left (+1) or right (-1) of the chain
    control_period: float = 0.01              # [s], motor torque zero-order hold (100 Hz encoders)
    rtol: float = 1e-6                        # integrator local error tolerance (relative to l0)

    # ---------------------------------------------------------------- derived quantities
    @property
    def k_bond(self) -> float:
        return self.bond_stiffness if self.bond_stiffness > 0 else 1000.0 * self.mean_b / self.arm_length ** 2

    @property
    def bond_damping_value(self) -> float:
        """Damping of the stiff arm springs [N s/m].

        The real arms are rigid; we model them as stiff springs (k). Undamped, those springs ring
        (inertial) or leave stretching undamped (overdamped, a singular friction matrix when
        beta = 0). The automatic value damps the arm mode critically (inertial, 2 sqrt(k m)) and
        at least at Gamma/l0^2, so that arm stretching relaxes on the time scale
        (Gamma/B) / (k l0^2/B): fast, but without microscopic steps.
        """
        if self.bond_damping > 0:
            return self.bond_damping
        return max(self.mean_gamma / self.arm_length ** 2, 2.0 * math.sqrt(self.k_bond * self.mass))

    @property
    def mean_b(self) -> float:
        b = self.hinge_stiffness
        return float(sum(b) / len(b)) if isinstance(b, (list, tuple)) else float(b)

    @property
    def mean_gamma(self) -> float:
        g = self.hinge_damping
        return float(sum(g) / len(g)) if isinstance(g, (list, tuple)) else float(g)

    @property
    def time_unit(self) -> float:
        """Viscous time scale Gamma/B [s]."""
        return self.mean_gamma / self.mean_b

    def dimensionless(self) -> dict[str, float]:
        """The groups of SI Sec. "Non-dimensionalisation"."""
        b, g, l0 = self.mean_b, self.mean_gamma, self.arm_length
        return {'ko_over_b': self.ko / b, 'm_tilde': self.mass * b * l0 ** 2 / g ** 2,
                'beta_tilde': self.substrate_friction * l0 / g, 'k_tilde': self.k_bond * l0 ** 2 / b,
                'N': self.n_vertices}

    def per_vertex(self, name: str) -> list[float]:
        v = getattr(self, name)
        if isinstance(v, (list, tuple)):
            return [float(x) for x in v]
        return [float(v)] * self.n_vertices

    # ---------------------------------------------------------------- validation
    def validate(self) -> 'ChainParams':
        _check('n_vertices', self.n_vertices, isinstance(self.n_vertices, int) and self.n_vertices >= 2,
               'an integer >= 2')
        _check('n_vertices', self.n_vertices, self.n_vertices <= 1000, 'an integer in [2, 1000]')
        for name in ('arm_length', 'tau_max', 'control_period', 'rtol', 'stick_velocity'):
            v = _finite(name, getattr(self, name))
            _check(name, v, v > 0, 'must be > 0')
        _check('rtol', self.rtol, self.rtol <= 1e-2, 'must be in (0, 1e-2]')
        for name in ('mass', 'bond_stiffness', 'bond_damping', 'substrate_friction', 'gravity', 'contact_stiffness',
                     'slide_friction',
                     'friction_coefficient'):
            v = _finite(name, getattr(self, name))
            _check(name, v, v >= 0, 'must be >= 0')
        for name in ('ko', 'digital_stiffness', 'theta0', 'ground_y', 'buckle_sign', 'follower_force'):
            _finite(name, getattr(self, name))
        _check('theta0', self.theta0, 0 < self.theta0 < 2 * math.pi, 'must be in (0, 2 pi) rad')
        for name, allowed_min in (('hinge_stiffness', 0.0), ('hinge_damping', 0.0)):
            values = self.per_vertex(name)
            _check(name, getattr(self, name), len(values) == self.n_vertices,
                   f'a number or a list of n_vertices = {self.n_vertices} numbers')
            for i, v in enumerate(values):
                v = _finite(f'{name}[{i}]', v)
                _check(f'{name}[{i}]', v, v >= allowed_min, 'must be >= 0')
        _check('hinge_stiffness', self.hinge_stiffness, self.mean_b > 0 or self.bond_stiffness > 0,
               'must be > 0 somewhere, or set bond_stiffness')
        for name in ('left_end', 'right_end'):
            _check(name, getattr(self, name), getattr(self, name) in END_TYPES, f'one of {END_TYPES}')
        free = self.free_vertices()
        _check('n_vertices', self.n_vertices, free > 0,
               f'leaves no vertex free to move with left_end = {self.left_end}, right_end = {self.right_end}'
               f'{" and clamp_anchor" if self.clamp_anchor else ""} ('
               + ('a pinned end, or a clamped one with clamp_anchor, fixes its end vertex)' if self.clamp_anchor
                  else 'a pinned end fixes its end vertex, a clamped one its two end vertices)'))
        _check('slide_end', self.slide_end, self.slide_end in ('', 'left', 'right'), "'', 'left' or 'right'")
        if self.slide_end:
            end = self.left_end if self.slide_end == 'left' else self.right_end
            _check('slide_end', self.slide_end, end != 'free', 'the sliding end must be pinned or clamped')
        if self.slide_friction:
            _check('slide_friction', self.slide_friction, bool(self.slide_end), 'needs slide_end (a sliding clamp)')
            _check('slide_friction', self.slide_friction, self.mass > 0, 'needs mass > 0 (inertial dynamics)')
        for name in ('gravity_direction', 'slide_direction', 'chain_direction'):
            vec = getattr(self, name)
            _check(name, vec, len(vec) == 2 and all(math.isfinite(float(c)) for c in vec)
                   and math.hypot(*vec) > 0, 'a non-zero 2-vector')
        for i, ob in enumerate(self.obstacles):
            _check(f'obstacles[{i}]', ob, len(ob) == 3 and all(math.isfinite(float(c)) for c in ob)
                   and ob[2] > 0, '(x, y, radius) with radius > 0 [m]')
        tilt = _finite('tilt', self.tilt)
        _check('tilt', self.tilt, abs(tilt) < math.pi / 2, 'must be in (-pi/2, pi/2) rad')
        gs = _finite('ground_strain', self.ground_strain)
        if gs != 0:
            _check('ground_strain', gs, 0 < gs < 1, 'must be in (0, 1)')
            _check('ground_strain', gs, self.ground, 'needs ground: true')
            ends = (self.left_end, self.right_end)
            _check('ground_strain', gs, ends.count('free') == 1,
                   f'needs exactly one free end (the foot); left_end, right_end = {ends}')
            _check('ground_strain', gs, self.strain == 0, 'cannot be combined with strain (both ends fixed)')
            foot = self.foot_direction()
            _check('ground_strain', gs, foot[1] < -0.05,
                   'needs the chain to stand on the ground: the direction from the fixed end to the foot '
                   f'(chain_direction rotated by tilt) must point down, got ({foot[0]:.3g}, {foot[1]:.3g})')
        _check('bed_beads', self.bed_beads, isinstance(self.bed_beads, int) and 0 <= self.bed_beads <= 5000,
               'an integer in [0, 5000]')
        if self.bed_beads:
            _check('bed_beads', self.bed_beads, self.ground, 'needs ground: true (the bed lies on the ground line)')
            for name in ('bed_width', 'bead_radius', 'bead_mass', 'bead_stiffness', 'chain_radius'):
                v = _finite(name, getattr(self, name))
                _check(name, v, v > 0, 'must be > 0')
            for name in ('bead_drag', 'bead_friction'):
                v = _finite(name, getattr(self, name))
                _check(name, v, v >= 0, 'must be >= 0')
            _check('bed_substeps', self.bed_substeps, isinstance(self.bed_substeps, int) and self.bed_substeps >= 1,
                   'an integer >= 1')
            v = _finite('bed_settle', self.bed_settle)
            _check('bed_settle', v, v >= 0, 'must be >= 0 [s]')
            dt = self.control_period / self.bed_substeps
            limit = 0.2 * math.sqrt(self.bead_mass / self.bead_stiffness)
            _check('bed_substeps', self.bed_substeps, dt <= limit,
                   f'too few: a bead step of {dt:.3g} s exceeds 0.2 sqrt(bead_mass / bead_stiffness) = {limit:.3g} s '
                   '(explicit bead dynamics would be unstable)')
        ramp = _finite('ground_ramp', self.ground_ramp)
        _check('ground_ramp', ramp, ramp >= 0, 'must be >= 0 [s]')
        _check('ground_ramp', ramp, ramp == 0 or gs != 0, 'needs ground_strain > 0')
        lb, lt = _finite('lower_by', self.lower_by), _finite('lower_time', self.lower_time)
        if lb:
            _check('lower_by', lb, lb > 0, 'must be >= 0 [m]')
            _check('lower_by', lb, (self.left_end, self.right_end).count('free') == 1,
                   'needs exactly one free end (a standing chain)')
            _check('lower_by', lb, not gs, 'cannot be combined with ground_strain')
            _check('lower_time', lt, lt >= 0, 'must be >= 0 [s]')
        _finite('strain', self.strain)
        span = self.span_bonds()
        max_strain = 1.0 - 1e-3
        _check('strain', self.strain, -0.5 <= self.strain <= max_strain,
               f'must be in [-0.5, {max_strain}] (compression dl = strain x {span} arms must be shorter '
               f'than the chain: strain >= 1 folds it flat)')
        if self.strain != 0:
            _check('strain', self.strain, span > 0,
                   'needs fixed vertices at both ends (left_end and right_end pinned or clamped)')
        return self

    def direction(self) -> tuple[float, float]:
        """Unit vector from vertex 0 to vertex N-1 at rest: chain_direction rotated by tilt."""
        return rest_direction(self.chain_direction, self.tilt)

    def foot_direction(self) -> tuple[float, float]:
        """Unit vector from the fixed end toward the free end (the foot) of a standing chain."""
        d = self.direction()
        return d if self.right_end == 'free' else (-d[0], -d[1])

    def ground_compression(self) -> float:
        """dl [m] by which the ground pushes in the foot of a standing chain (ground_strain)."""
        return self.ground_strain * (self.n_vertices - 1) * self.arm_length

    def fixed_at(self, end: str) -> int:
        """How many vertices an end of type ``end`` fixes: none when free, its end vertex when pinned,
        its two end vertices when clamped, or with ``clamp_anchor`` its end vertex (and an anchor
        node beyond it, the clamp bar)."""
        return {'free': 0, 'pinned': 1, 'clamped': 1 if self.clamp_anchor else 2}[end]

    def free_vertices(self) -> int:
        """How many vertices the ends leave free to move (the two ends may fix the same vertex)."""
        n = self.n_vertices
        left, right = self.fixed_at(self.left_end), self.fixed_at(self.right_end)
        return max(0, n - len(set(range(left)) | set(range(n - right, n))))

    def span_bonds(self) -> int:
        """Number of arms between the innermost fixed vertices of the two ends (0 if an end is free)."""
        if self.left_end == 'free' or self.right_end == 'free':
            return 0
        return self.n_vertices + 1 - self.fixed_at(self.left_end) - self.fixed_at(self.right_end)

    def compression(self) -> float:
        """End-to-end compression dl [m]."""
        return self.strain * self.span_bonds() * self.arm_length

    def replace(self, **changes: Any) -> 'ChainParams':
        return dataclasses.replace(self, **changes)


def material(name: str) -> dict[str, float]:
    """Hinge stiffness and damping of a paper material preset."""
    try:
        return dict(MATERIALS[name])
    except KeyError:
        raise ParameterError(f'material = {name!r} is not allowed: one of {sorted(MATERIALS)}')
