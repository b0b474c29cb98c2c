"""Pluggable vertex controllers: the law a vertex's motor runs (the paper's odd torque by default).

A researcher who wants to try another controller names it in the scenario (``controller``), with
keyword arguments for it (``controller_args``); no other file of ours changes. Every vertex process
loads it (DDS runs), and so does the in-process run (``--transport local``), through this one
module, so that a lockstep DDS run and a local run compute the same torques from the same angles.

How the pieces fit:

* ``controller: FILE.py:NAME`` (a path; in a scenario file relative to that file, on the command
  line relative to the current directory) or ``package.module:NAME`` (importable in every process).
* ``NAME`` is called once per vertex with a :class:`VertexInfo` and the ``controller_args`` as
  keyword arguments, and returns the vertex's law: a callable taking a :class:`ControlInput` and
  returning the motor torque [N m]. A class with ``__init__(self, vertex, **args)`` and
  ``__call__(self, inp)`` does; so does a function returning a closure.
* The law may keep state (filters, delays): it is called exactly once per control tick in lockstep
  (a tick the bridge sends again gets the same torque again, without a call) and once per reading
  in realtime. Its module is executed afresh for every vertex, as a DDS run's one process per
  vertex executes it once: a local run builds every vertex's law in one process, and module
  globals are then still the vertex's own (a FILE.py and a package.module alike; a package's
  ``__init__`` or a compiled module is imported once and shared).
* What a vertex knows is what the robot's vertex knows: its own hinge angle deviation, its two
  neighbours' (0.0 for a missing neighbour or one without a hinge, the paper's end rule), the tick
  and the live values of ``ko``, ``tau_max`` and ``digital_stiffness`` (a sweep or a scheduled
  ``set`` changes them during a run).
* The motor saturates whatever the law asks: the torque is clipped to +-tau_max. A law that raises,
  or returns something that is not a finite number, stops the run with a :class:`ControllerError`
  naming the controller, the vertex, the tick and the value.
* A disabled motor or a vertex without a hinge never calls its law.

The default (``controller`` empty) is :func:`sim_bridge.torque_law.odd_torque`, called directly.
``oddchain_nodes/oddchain_nodes/controllers/`` holds worked examples (``delayed_odd``: the odd
torque computed from angles some ticks old).
"""
from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple

from .torque_law import odd_torque, saturate


class ControllerError(ValueError):
    """A controller that cannot be loaded, or whose law failed during a run."""


@dataclass(frozen=True)
class VertexInfo:
    """What a vertex's controller is built with (once, at start)."""
    index: int                  # this vertex, 0 .. n_vertices - 1
    n_vertices: int
    control_period: float       # [s] between two readings (1 / control rate)


class ControlInput(NamedTuple):
    """One control tick's inputs of a vertex's law (SI units: rad, N m/rad, N m, s). Immutable; a
    NamedTuple, built at every call in 0.3 us where a frozen dataclass took 1 us (``bench physics``)."""
    tick: int
    t: float                    # tick * control_period [s]
    dtheta_prev: float          # neighbour i-1's hinge angle deviation theta - theta0 [rad] (0.0: none)
    dtheta_self: float          # this vertex's [rad]
    dtheta_next: float          # neighbour i+1's [rad] (0.0: none)
    ko: float                   # live k^o [N m/rad]
    tau_max: float              # live motor saturation [N m] (the torque is clipped to it afterwards)
    digital_stiffness: float    # live B_d [N m/rad]


#: A vertex's law as the torque loops call it:
#: law(tick, dtheta_prev, dtheta_self, dtheta_next, ko, tau_max, digital_stiffness) -> (torque, saturated).
Law = Callable[[int, float, float, float, float, float, float], 'tuple[float, bool]']


def default_law(tick: int, prev: float, own: float, nxt: float, ko: float, tau_max: float,
                digital_stiffness: float) -> tuple[float, bool]:
    """The paper's saturated odd torque (the default controller)."""
    return odd_torque(prev, own, nxt, ko, tau_max, digital_stiffness, True)


def check_spec(spec: str) -> str:
    """The spec's syntax: '' (the default), 'FILE.py:NAME' or 'package.module:NAME'."""
    if spec == '':
        return spec
    target, sep, name = spec.rpartition(':')
    if not sep or not target or not name.isidentifier():
        raise ControllerError(f"controller = {spec!r} is not allowed: 'FILE.py:NAME' or 'package.module:NAME' "
                              "(NAME builds a vertex's law), or '' for the paper's odd torque")
    if not target.endswith('.py') and not all(part.isidentifier() for part in target.split('.')):
        raise ControllerError(f"controller = {spec!r} is not allowed: {target!r} is neither a .py file nor a "
                              'dotted module name')
    return spec


def resolve(spec: str, base: Path) -> str:
    """A 'FILE.py:NAME' spec with FILE made absolute against ``base`` (other specs unchanged)."""
    check_spec(spec)
    target, _, name = spec.rpartition(':')
    if not target.endswith('.py'):
        return spec
    return f'{(base / Path(target).expanduser()).resolve()}:{name}'


def _execute(mod_name: str, path: Path, spec: str, what: str):
    """A fresh copy of the module in ``path``, executed under ``mod_name`` (registered in sys.modules,
    where dataclasses and pickling look a module up; a later copy of the same controller replaces it)."""
    loader_spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[mod_name] = module
    try:
        loader_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[mod_name]
        raise ControllerError(f'controller = {spec!r}: importing {what} failed: '
                              f'{type(exc).__name__}: {exc}') from exc
    return module


def load_factory(spec: str) -> Callable[..., Any]:
    """The object that ``spec`` names, from a copy of its module executed for this call (one per
    vertex): a FILE.py, or the source file of a package.module (imported as usual when it is a
    package or has no Python source)."""
    check_spec(spec)
    target, _, name = spec.rpartition(':')
    if target.endswith('.py'):
        path = Path(target)
        if not path.is_file():
            raise ControllerError(f'controller = {spec!r} is not allowed: no such file {target}')
        module = _execute(f'oddchain_controller_{abs(hash(str(path.resolve())))}', path, spec, target)
    else:
        try:
            found = importlib.util.find_spec(target)          # imports the parent packages
            if found is None:
                raise ModuleNotFoundError(f'no module named {target!r}')
            fresh = found.submodule_search_locations is None and (found.origin or '').endswith('.py')
            module = None if fresh else importlib.import_module(target)
        except Exception as exc:
            raise ControllerError(f'controller = {spec!r} is not allowed: cannot import {target} '
                                  f'({type(exc).__name__}: {exc})') from exc
        if fresh:                                             # same parent: relative imports still work
            parent, _, leaf = target.rpartition('.')
            module = _execute(f'{parent + "." if parent else ""}_oddchain_vertex_copy_of_{leaf}',
                              Path(found.origin), spec, target)
    factory = getattr(module, name, None)
    if not callable(factory):
        raise ControllerError(f'controller = {spec!r} is not allowed: {target} has no callable {name!r}')
    return factory


class VertexController:
    """One vertex's user law, wrapped: built once, called per tick, its torque checked and saturated."""

    def __init__(self, spec: str, args: dict[str, Any], info: VertexInfo):
        self.spec, self.info = spec, info
        factory = load_factory(spec)
        try:
            self._law = factory(info, **dict(args))
        except Exception as exc:
            raise ControllerError(f'controller {spec} could not be built for vertex {info.index} with '
                                  f'controller_args {dict(args)!r}: {type(exc).__name__}: {exc}') from exc
        if not callable(self._law):
            raise ControllerError(f'controller {spec} returned {self._law!r} for vertex {info.index}: expected '
                                  'a callable law(ControlInput) -> torque [N m]')

    def __call__(self, tick: int, prev: float, own: float, nxt: float, ko: float, tau_max: float,
                 digital_stiffness: float) -> tuple[float, bool]:
        inp = ControlInput(tick, tick * self.info.control_period, prev, own, nxt, ko, tau_max, digital_stiffness)
        try:
            raw = self._law(inp)
        except Exception as exc:
            raise ControllerError(f'controller {self.spec} raised at vertex {self.info.index}, tick {tick}: '
                                  f'{type(exc).__name__}: {exc}') from exc
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            raise ControllerError(f'controller {self.spec} returned {raw!r} at vertex {self.info.index}, tick '
                                  f'{tick}: a torque must be a finite number [N m]')
        return saturate(float(raw), tau_max)


def vertex_law(spec: str, args: dict[str, Any], info: VertexInfo) -> Law:
    """The law a vertex runs: the default odd torque for an empty spec, else the user's controller."""
    return default_law if spec == '' else VertexController(spec, args, info)


def source_text(spec: str, limit: int = 1 << 20) -> str:
    """The source of the file that defines the controller (for a recording's metadata, so that a run can
    be told and redone from its recording), or '' when it cannot be found; at most ``limit`` chars."""
    if spec == '':
        return ''
    target = spec.rpartition(':')[0]
    try:
        if target.endswith('.py'):
            path = Path(target)
        else:
            found = importlib.util.find_spec(target)
            path = Path(found.origin) if found is not None and found.origin else None
        return path.read_text(errors='replace')[:limit] if path is not None and path.is_file() else ''
    except (OSError, ImportError, ValueError):
        return ''


def check(spec: str, args: dict[str, Any], n_vertices: int, control_period: float) -> None:
    """Load the controller and build it for vertex 0: the errors a run would meet as its vertex
    processes start (no such file, a failing import, arguments it does not take), met before any
    process starts. The law is not called (a stateful law sees only the run's ticks); the instance is
    thrown away."""
    vertex_law(spec, args, VertexInfo(0, n_vertices, control_period))
