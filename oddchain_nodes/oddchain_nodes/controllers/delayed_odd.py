"""The paper's odd torque computed from angles ``delay_ticks`` control ticks old.

A sense-to-actuate delay on top of the emulation's own (one tick of zero-order hold): the paper bounds
its hardware's response time by 50 ms, five ticks at 100 Hz. Until ``delay_ticks`` readings have come
in, the motor gives no torque. Use it as::

    ./oddchain run truss --set controller=oddchain_nodes.controllers.delayed_odd:DelayedOdd \\
        --set controller_args='{delay_ticks: 5}'

The law keeps state (the last angles), so it relies on being called once per tick
(:mod:`sim_bridge.controller`). To see how the delay slows the snapping::

    ./oddchain sweep truss --param controller_args.delay_ticks --values 0,2,5,10 \
        --set controller=oddchain_nodes.controllers.delayed_odd:DelayedOdd
"""
from __future__ import annotations

from collections import deque

from sim_bridge.controller import ControlInput, VertexInfo


class DelayedOdd:
    """k^o (dtheta_{i+1} - dtheta_{i-1}) + B_d dtheta_i of ``delay_ticks`` ticks ago (0: the paper's law)."""

    def __init__(self, vertex: VertexInfo, delay_ticks: int = 5):
        # A whole number, also as a float (a sweep's values are: --param controller_args.delay_ticks).
        whole = isinstance(delay_ticks, (int, float)) and not isinstance(delay_ticks, bool) and \
            float(delay_ticks).is_integer()
        if not whole or not 0 <= delay_ticks <= 1000:
            raise ValueError(f'delay_ticks = {delay_ticks!r} is not allowed: an integer in [0, 1000]')
        self._past: deque = deque(maxlen=int(delay_ticks) + 1)

    def __call__(self, inp: ControlInput) -> float:
        self._past.append((inp.dtheta_prev, inp.dtheta_self, inp.dtheta_next))
        if len(self._past) < self._past.maxlen:
            return 0.0
        prev, own, nxt = self._past[0]
        return inp.ko * (nxt - prev) + inp.digital_stiffness * own
