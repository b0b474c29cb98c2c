"""The paper's odd torque plus a digital Maxwell arm: a spring in series with a dashpot, per hinge.

The paper's Agilus 30 hinges follow a generalised Maxwell law, which its Kelvin-Voigt B and Gamma
simplify (Methods, "an oversimplification"). With this controller each motor adds the torque of one
Maxwell arm to the odd torque: a spring ``stiffness`` [N m/rad] in series with a dashpot, which
relaxes with the time constant ``relaxation_time`` [s]. The arm's own angle q follows the hinge,
dq/dt = (dtheta - q) / relaxation_time, and its torque is stiffness * (dtheta - q). Fast motion meets
the spring, slow motion the dashpot (stiffness * relaxation_time [N m s/rad]) and a bend that is
held meets nothing: the arm starts relaxed at dtheta = 0 (the straight chain, as a hinge band is
made). The torque has the sign of the paper's angular tension (the paper's tau_i = B dtheta_i + ...
restores), so a positive ``stiffness`` resists a bend, as ``digital_stiffness`` does.

``odd_max`` [N m] saturates the odd torque alone; the motor then saturates the sum at tau_max as
usual. To let the arm stand for the hinge's material rather than for a motor, raise tau_max above
what the arm needs (``--set tau_max=1``) and give the motor's bound as ``odd_max``::

    ./oddchain run walker --set ko=0.00846 --set tau_max=1 --set hinge_damping=1e-3 \\
        --set controller=oddchain_nodes.controllers.maxwell_arm:MaxwellArm \\
        --set controller_args='{stiffness: 7.38e-3, relaxation_time: 1.0, odd_max: 0.012}'

The arm keeps state (q), so it relies on being called once per tick (:mod:`sim_bridge.controller`);
between two ticks the hinge angle is held, and q relaxes toward it exactly.
"""
from __future__ import annotations

import math

from sim_bridge.controller import ControlInput, VertexInfo


def _number(name: str, value, low: float, high: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (low <= value <= high):
        raise ValueError(f'{name} = {value!r} is not allowed: {what}')
    return float(value)


class MaxwellArm:
    """k^o (dtheta_{i+1} - dtheta_{i-1}) + B_d dtheta_i (clipped at ``odd_max``) + stiffness (dtheta_i - q)."""

    def __init__(self, vertex: VertexInfo, stiffness: float = 0.0, relaxation_time: float = 1.0,
                 odd_max: float | None = None):
        self.stiffness = _number('stiffness', stiffness, 0.0, 10.0, '[N m/rad], in [0, 10]')
        tau = _number('relaxation_time', relaxation_time, 1e-6, 1e12, '[s], in [1e-6, 1e12]')
        self.odd_max = None if odd_max is None else _number('odd_max', odd_max, 0.0, 10.0, '[N m], in [0, 10]')
        self._keep = math.exp(-vertex.control_period / tau)    # the part of (q - dtheta) left after a tick
        self.q = 0.0                                             # the arm's own angle [rad]: relaxed straight

    def __call__(self, inp: ControlInput) -> float:
        own = inp.dtheta_self
        odd = inp.ko * (inp.dtheta_next - inp.dtheta_prev) + inp.digital_stiffness * own
        if self.odd_max is not None:
            odd = max(-self.odd_max, min(self.odd_max, odd))
        arm = self.stiffness * (own - self.q)
        self.q = own + (self.q - own) * self._keep               # over the tick to come, own held
        return odd + arm
