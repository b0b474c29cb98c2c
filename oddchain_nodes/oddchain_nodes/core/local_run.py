"""In-process run of a scenario (``--transport local``): the engine and the vertex torque law called
directly, tick by tick, with the same encoder quantisation and zero-order hold as the DDS bridge.

The DDS lockstep run (bridge + one process per vertex) must reproduce this run exactly; both use
:class:`TickLoop` for the world's side of a tick, so the only thing that differs is how the torques
travel (function call here, DDS messages there).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sim_bridge.controller import ControllerError, VertexInfo, vertex_law
from sim_bridge.encoder import angle_to_counts, counts_to_angle
from sim_bridge.physics import ChainEngine, SimulationDiverged
from sim_bridge.physics import ParameterError
from sim_bridge.torque_law import chain_torques

from .analysis import (Trajectory, changed_in_window, digger_observables, generic_observables, kick_recovery,
                       locomotion_axis, locomotion_observables, response_time, truss_observables, value_in_force,
                       wave_observables)
from .scenario import Scenario


@dataclass
class Recording:
    """What a run recorded, tick by tick (kept even when the run stops early)."""
    t: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    dtheta: list = field(default_factory=list)
    torques: list = field(default_factory=list)

    def add(self, t: float, pos: np.ndarray, dth: np.ndarray, tq: np.ndarray) -> None:
        self.t.append(t)
        self.positions.append(pos.copy())
        self.dtheta.append(dth.copy())
        self.torques.append(np.array(tq, float))

    def drop_partial_tick(self) -> None:
        """Keep only the ticks recorded whole. A signal (Python raises KeyboardInterrupt wherever the
        interpreter is) can stop :meth:`add` between two appends; the ragged lists then made the bridge's
        summary raise and its result was lost (a Ctrl-C test, 2026-12-22)."""
        n = min(len(self.t), len(self.positions), len(self.dtheta), len(self.torques))
        for series in (self.t, self.positions, self.dtheta, self.torques):
            del series[n:]

    def trajectory(self, direction) -> Trajectory:
        n = len(self.t)
        return Trajectory(np.array(self.t), np.array(self.positions).reshape(n, -1, 2),
                          np.array(self.dtheta).reshape(n, -1), np.array(self.torques).reshape(n, -1),
                          np.asarray(direction, float) / np.linalg.norm(direction))


class TickLoop:
    """The world's side of the control loop: schedule, encoder readings, ZOH torques, recording."""

    def __init__(self, scn: Scenario):
        self.scn = scn
        self.engine = ChainEngine(scn.chain)
        self.params = scn.chain
        self.cpr = int(scn.run['encoder_counts'])
        self.n_ticks = int(round(scn.duration / scn.chain.control_period))
        self.rec = Recording()
        self._events = list(scn.schedule)
        self.kicks_applied = 0
        eng = self.engine
        # The vertex initial_kick moves (-1: none is free).
        self.kick_vertex = kick_vertex(scn, eng)
        if scn.run['initial_kick'] and self.kick_vertex >= 0:
            if eng.fixed[eng.vertex_node[self.kick_vertex]]:
                raise ParameterError(f'kick_vertex = {self.kick_vertex} is not allowed: that vertex is clamped')
            d = scn.run['initial_kick'] * eng._nrm
            eng.kick(self.kick_vertex, 'displacement', d[0], d[1])
        on = set(running_motors(scn, eng.has_hinge))
        self.enabled = [i in on for i in range(scn.chain.n_vertices)]
        self.ko = scn.chain.ko
        self.tau_max = scn.chain.tau_max
        self.digital_stiffness = scn.chain.digital_stiffness
        # Each vertex's control law, built as a vertex process builds it (None: the odd torque, called
        # directly). The control period reaches the law as a vertex's does: 1 / (1 / control_period).
        self.laws = None
        if scn.run['controller']:
            period = 1.0 / (1.0 / scn.chain.control_period)
            self.laws = [vertex_law(scn.run['controller'], scn.run['controller_args'],
                                    VertexInfo(i, scn.chain.n_vertices, period)) if on else None
                         for i, on in enumerate(self.enabled)]

    def apply_schedule(self, on_set: Callable[[dict], None] | None = None) -> None:
        """Apply every scheduled event due at the current tick's start time."""
        t = self.engine.tick * self.params.control_period
        while self._events and self._events[0].t <= t + 1e-12:
            ev = self._events.pop(0)
            if ev.kind == 'kick':
                self.engine.kick(**ev.args)
                self.kicks_applied += 1
            else:
                self.apply_set(ev.args)
                if on_set:
                    on_set(ev.args)

    def apply_set(self, args: dict) -> None:
        """A ``set`` event's world side: strain on the engine, the controller's values (ko, tau_max,
        digital_stiffness) kept here for the local law and the live bound; scheduled or made live."""
        if 'strain' in args:
            self.engine.set_strain(args['strain'])
        for k in ('ko', 'tau_max', 'digital_stiffness'):
            if k in args:
                setattr(self, k, args[k])

    def encoder_counts(self) -> list[int]:
        theta = self.engine.angles()
        return [angle_to_counts(float(a), self.cpr) for a in theta]

    def quantised_dtheta(self, counts: list[int]) -> list[float]:
        th0 = self.params.theta0
        return [counts_to_angle(c, self.cpr) - th0 if h else 0.0 for c, h in zip(counts, self.engine.has_hinge)]

    def advance(self, torques) -> None:
        eng = self.engine
        tq = np.clip(np.asarray(torques, float), -self.tau_max, self.tau_max)     # the live bound (schedule)
        self.rec.add(eng.t, eng.positions(), eng.dtheta(), tq)
        eng.step(tq)


@dataclass
class RunResult:
    summary: dict
    recording: Recording
    error: Optional[str] = None
    has_hinge: tuple = ()
    beads: Optional[np.ndarray] = None       # final bead positions (N_beads, 2) [m] of a granular bed
    # The chain after the last tick (positions [m], angle deviations [rad]), which the recording's rows
    # (the state before each tick) leave out; None after an error. A recording's last state.
    final_positions: Optional[np.ndarray] = None
    final_dtheta: Optional[np.ndarray] = None


def observables(loop: 'TickLoop') -> dict:
    """The run's observables, chosen by its scenario's ``analysis`` field."""
    scn, rec = loop.scn, loop.rec
    if not rec.t:
        return {}
    return scenario_observables(scn, rec.trajectory(scn.chain.direction()), loop.engine, loop.kick_vertex,
                                loop.engine.bed)


def setting_series(scn: Scenario, key: str, t) -> np.ndarray:
    """The value of the chain's ``key`` (ko, tau_max, digital_stiffness, strain) in force at each tick
    start time ``t`` [s]: the scenario's, changed by its ``set`` events (scheduled, or made live and
    merged in: ``scenario.with_events``) from the tick they are applied at, as
    :meth:`TickLoop.apply_schedule` applies them."""
    return value_in_force(getattr(scn.chain, key),
                          [(ev.t, ev.args[key]) for ev in scn.schedule if ev.kind == 'set' and key in ev.args], t)


def tau_max_series(scn: Scenario, t) -> np.ndarray:
    """The motors' saturation [N m] in force at each tick start time ``t`` [s] (:func:`setting_series`)."""
    return setting_series(scn, 'tau_max', t)


def running_motors(scn: Scenario, has_hinge) -> list[int]:
    """The vertices whose motors run: those with a hinge, less the scenario's ``disabled_vertices``."""
    return [i for i, h in enumerate(has_hinge) if h and i not in scn.run['disabled_vertices']]


def encoder_count_rad(scn: Scenario) -> float:
    """One count of the scenario's encoders [rad]: the least angle the robot can see."""
    return counts_to_angle(1, int(scn.run['encoder_counts']))


def kick_vertex(scn: Scenario, eng: ChainEngine) -> int:
    """The vertex ``initial_kick`` moves: ``kick_vertex``, or for -1 the free vertex in the middle of the
    chain (-1 if none is free)."""
    if scn.run['kick_vertex'] >= 0:
        return int(scn.run['kick_vertex'])
    free = [i for i in range(eng.p.n_vertices) if not eng.fixed[eng.vertex_node[i]]]
    return free[len(free) // 2] if free else -1


def scenario_observables(scn: Scenario, tr: Trajectory, eng: ChainEngine, kick_vertex: int, bed=None) -> dict:
    """The observables of ``scn.analysis`` from a trajectory: a run's own (:func:`observables`) or a
    recording's (``recording_analysis.analyze``). ``eng`` supplies the chain's set-up (hinges, fixed
    vertices, ground line: a fresh engine of the scenario will do); ``bed`` the final granular bed."""
    hinges = [i for i, h in enumerate(eng.has_hinge) if h]
    free = [i for i in range(scn.chain.n_vertices) if not eng.fixed[eng.vertex_node[i]]]
    if scn.analysis == 'truss':      # labelled with the ko and B in force at the end (a schedule may change them)
        series = {k: setting_series(scn, k, tr.t) for k in ('ko', 'digital_stiffness')}
        out = truss_observables(tr, scn.chain.mean_b + float(series['digital_stiffness'][-1]), scn.chain.mean_gamma,
                                float(series['ko'][-1]), (hinges[0], hinges[-1]))
        changed = changed_in_window(tr, series)
        if changed:
            out['changed_in_analysis_window'] = changed
        return out
    count = encoder_count_rad(scn)
    out = generic_observables(tr, tau_max_series(scn, tr.t), running_motors(scn, eng.has_hinge), count)
    if scn.analysis == 'wave':
        out.update(wave_observables(tr, kick_vertex))
    if scn.analysis in ('locomotion', 'kick_recovery'):
        _, axis = locomotion_axis(scn.chain.slide_end, scn.chain.slide_direction, scn.chain.direction())
        out.update(locomotion_observables(tr, axis, eng.ground_y, free, count,
                                          'stepping' if scn.chain.slide_end else 'crawling'))
        out['ground_y_m'] = eng.ground_y
    if scn.analysis == 'digger':
        loco = locomotion_observables(tr, scn.chain.direction(), eng.ground_y, free, count)
        out.update({k: loco[k] for k in ('shape_wave_direction', 'shape_wave_phase_rad', 'frequency_hz') if k in loco})
        if bed is not None:
            out.update(digger_observables(bed))
    if scn.analysis == 'response_time':
        kick = next((e for e in scn.schedule if e.kind == 'kick'), None)
        if kick is not None:
            v = kick.args['vertex']
            observer = v + 1 if v + 1 in hinges else v - 1
            out.update(response_time(tr, kick.t, observer, scn.chain.control_period))
    if scn.analysis == 'kick_recovery':
        # The kicks the trajectory saw, from where it starts to where it ends: a run stopped early
        # (Ctrl-C, a hand's kicks in realtime) has not reached the rest, and its last recovery ends with
        # it, not at duration; a recording that joined late (``oddchain record``) has no 'before' for
        # the kicks made before it started.
        t_start, t_end = float(tr.t[0]), float(tr.t[-1])
        kicks = [e.t for e in scn.schedule if e.kind == 'kick' and t_start < e.t < t_end]
        gaps = np.diff([t_start] + kicks + [t_end])
        out.update(kick_recovery(tr, kicks, hinges, float(min(scn.run['recovery_window'], gaps.min()))))
    return out


def run_local(scn: Scenario, progress: Callable[[int, int], None] | None = None) -> RunResult:
    loop = TickLoop(scn)
    t0 = time.perf_counter()
    error = None
    try:
        for n in range(loop.n_ticks):
            loop.apply_schedule()
            dth = loop.quantised_dtheta(loop.encoder_counts())
            torques, _ = chain_torques(dth, loop.engine.has_hinge, loop.ko, loop.tau_max,
                                       loop.digital_stiffness, loop.enabled, loop.laws, loop.engine.tick)
            loop.advance(torques)
            if progress and (n % 100 == 0 or n == loop.n_ticks - 1):
                progress(n + 1, loop.n_ticks)
    except (SimulationDiverged, ControllerError) as exc:      # the ticks done so far are kept and analysed
        error = str(exc)
    wall = time.perf_counter() - t0
    summary = {'scenario': scn.name, 'transport': 'local', 'clock': 'lockstep',
               'sim_time_s': loop.engine.t, 'wall_time_s': wall, 'ticks': loop.engine.tick,
               'n_vertices': scn.chain.n_vertices, 'kicks': loop.kicks_applied,
               'integrator_steps': loop.engine.stats.steps}
    summary.update(observables(loop))
    if error:
        summary['error'] = error
    bed = loop.engine.bed
    done = error is None and loop.engine.tick > 0
    return RunResult(summary, loop.rec, error, tuple(bool(h) for h in loop.engine.has_hinge),
                     None if bed is None else bed.pos.copy(),
                     np.array(loop.engine.positions()) if done else None, np.array(loop.engine.dtheta()) if done else None)


def final_angles(rec: Recording) -> list[float]:
    return [float(a) for a in rec.dtheta[-1]] if rec.dtheta else []

