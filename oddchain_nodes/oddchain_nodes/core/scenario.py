"""Scenarios: a YAML file per experiment, every parameter in SI units, validated before a run.

A scenario file looks like::

    name: truss
    description: odd von Mises truss, Fig. 3
    parameters:            # any ChainParams field, plus the run fields below
      n_vertices: 4
      material: silicone   # preset: sets hinge_stiffness and hinge_damping unless given
      strain: 0.04
      ko: 6.0e-3
      duration: 20.0       # [s] simulated time
    schedule:              # optional: timed kicks and parameter changes (paper protocol)
      - {t: 1.0, kick: {vertex: 1, mode: displacement, dx: 0.0, dy: 1.0e-4}}
      - {t: 10.0, set: {ko: 8.0e-3}}
    analysis: truss        # which observables the run reports

``--set key=value`` overrides any parameter (SI units; ``ko=0.01bit`` or ``tilt=5deg`` name another
unit, core/units.py), ``--set controller_args.NAME=VALUE`` one
argument of the scenario's controller (which a sweep can sweep). An unknown key, a value of the wrong type
or one out of range is refused with the field, the value and the reason.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sim_bridge.controller import ControllerError, check_spec, resolve
from sim_bridge.physics.params import ChainParams, ParameterError, material

from .units import suffixed

SCENARIO_DIR = Path(__file__).resolve().parent.parent / 'scenarios'

#: Run-level parameters (not part of the physics).
RUN_FIELDS: dict[str, tuple[type, Any, str]] = {
    'duration': (float, 10.0, 'simulated time [s], > 0'),
    'material': (str, '', 'hinge material preset'),
    'disabled_vertices': (list, [], 'vertex indices whose motors are off'),
    'initial_kick': (float, 0.0, 'transverse displacement [m] of the middle vertex at t = 0 (breaks symmetry)'),
    'kick_vertex': (int, -1, 'vertex that initial_kick moves; -1 = the middle free vertex'),
    'encoder_counts': (int, 4096, 'encoder counts per revolution (12-bit absolute encoder = 4096)'),
    'watchdog_timeout': (float, 0.05, 'motor command age [s] after which the bridge zeroes a torque'),
    'tick_timeout': (float, 2.0, 'lockstep: how long [s] the bridge waits for the torques of a tick'),
    'tick_resend': (float, 0.25, 'lockstep: after this long [s] without every torque, the bridge sends the '
                    "tick's readings again (a lost sample); keep it below the vertices' neighbour timeout (0.5 s)"),
    'respawn': (bool, False, 'the launcher respawns a vertex process that dies'),
    'keep_going': (bool, False, 'a vertex process that dies does not stop the run (its torque goes to 0)'),
    'rt_priority': (int, 0, 'DDS runs: SCHED_FIFO priority (1-99) of the bridge and vertex processes; 0 = normal scheduling'),
    'seed': (int, 0, 'random seed (noise, perturbations)'),
    'camera': (bool, False, 'DDS runs: start the camera and the marker tracker nodes'),
    'camera_fps': (float, 50.0, 'camera frame rate [frames/s], > 0'),
    'camera_metres_per_pixel': (float, 1.0e-3, 'camera scale [m/px], > 0'),
    'camera_noise': (float, 2.0, 'camera sensor noise sigma [grey levels], >= 0'),
    'analysis': (str, 'generic', 'which observables the run reports'),
    'recovery_window': (float, 6.0, 'kick_recovery: limit-cycle amplitude window [s] before a kick and at the end of its recovery'),
    'controller': (str, '', "the vertices' control law: 'FILE.py:NAME' or 'package.module:NAME' "
                   "(sim_bridge/controller.py); '' = the paper's saturated odd torque"),
    'controller_args': (dict, {}, 'keyword arguments for the controller (a mapping of names to numbers, '
                        'strings, booleans or lists)'),
}


class _Loader(yaml.SafeLoader):
    """YAML that reads numbers as YAML 1.2 does: ``3e-4`` is a float (PyYAML's YAML 1.1 wants ``3.0e-4``
    and gives the string '3e-4', which a controller argument would receive as it is)."""


_Loader.add_implicit_resolver('tag:yaml.org,2002:float', re.compile(
    r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'), list('-+0123456789.'))


def read_yaml(text: str) -> Any:
    """A scenario file or a --set value, as :class:`_Loader` reads it."""
    return yaml.load(text, Loader=_Loader)


_CHAIN_FIELDS = {f.name: f for f in dataclasses.fields(ChainParams)}
#: ``controller_args.NAME=VALUE`` (--set, or a sweep's --param) sets one argument of the controller.
ARG_PREFIX = 'controller_args.'
SCHEDULE_ACTIONS = ('kick', 'set')
#: Analyses a scenario may name in its ``analysis`` field (core/local_run.observables).
ANALYSES = ('generic', 'truss', 'wave', 'locomotion', 'kick_recovery', 'response_time', 'digger')
SCHEDULE_SET_KEYS = ('ko', 'strain', 'digital_stiffness', 'tau_max')


@dataclass
class ScheduleEvent:
    t: float
    kind: str                  # 'kick' | 'set'
    args: dict[str, Any]


@dataclass
class Scenario:
    name: str
    description: str
    chain: ChainParams
    run: dict[str, Any]
    schedule: list[ScheduleEvent] = field(default_factory=list)
    source: str = ''
    paper: str = ''            # which figure or section of the paper the scenario reproduces

    @property
    def duration(self) -> float:
        return float(self.run['duration'])

    @property
    def analysis(self) -> str:
        return str(self.run['analysis'])

    def all_parameters(self) -> dict[str, Any]:
        """Every parameter of the run, for metadata and JSON output."""
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self.chain).items()}
        out.update(self.run)
        return out


def _coerce(key: str, value: Any, kind: type) -> Any:
    """Convert a YAML or --set value to the field's type, or say why not. A float may carry a named
    unit (``0.01bit``, ``5deg``: core/units.py), for the fields that take one."""
    if isinstance(value, str) and kind is float:
        si = suffixed(key, value)
        if si is not None:
            return si
    if isinstance(value, str) and kind is not str:
        try:
            value = read_yaml(value)
        except yaml.YAMLError:
            raise ParameterError(f'{key} = {value!r} is not allowed: cannot be parsed')
    try:
        if kind is bool:
            if isinstance(value, bool):
                return value
            raise TypeError
        if kind is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise TypeError
            return int(value)
        if kind is float:
            if isinstance(value, bool):
                raise TypeError
            v = float(value)
            return v
        if kind in (list, tuple):
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                raise TypeError
            return list(value) if kind is list else tuple(float(x) for x in value)
        if kind is dict:
            if value is None:
                return {}
            if not isinstance(value, dict):
                raise TypeError
            return dict(value)
        if kind is str:
            return str(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{key} = {value!r} is not allowed: expected {kind.__name__}')
    return value


def _field_kind(name: str) -> type:
    f = _CHAIN_FIELDS[name]
    ann = str(f.type)
    if ann.startswith('int'):
        return int
    if ann.startswith('bool'):
        return bool
    if ann.startswith('str'):
        return str
    if ann.startswith('tuple'):
        return tuple
    if ann.startswith('list'):
        return list
    if 'Sequence' in ann:        # float | Sequence[float]: per-hinge values allowed
        return object
    return float


def allowed_keys() -> list[str]:
    return sorted(list(_CHAIN_FIELDS) + list(RUN_FIELDS))


def build(name: str, description: str, parameters: dict[str, Any], schedule: list | None = None,
          source: str = '', paper: str = '') -> Scenario:
    params = dict(parameters or {})
    unknown = [k for k in params if k not in _CHAIN_FIELDS and k not in RUN_FIELDS]
    if unknown:
        import difflib
        near = difflib.get_close_matches(unknown[0], allowed_keys(), n=3, cutoff=0.6)
        hint = f'; did you mean {" or ".join(near)}?' if near else ''
        raise ParameterError(f'{unknown[0]} = {params[unknown[0]]!r} is not allowed: unknown parameter{hint} '
                             f'(known: {", ".join(allowed_keys())})')
    run = {k: d for k, (_, d, _) in RUN_FIELDS.items()}
    for k in RUN_FIELDS:
        if k in params:
            run[k] = _coerce(k, params.pop(k), RUN_FIELDS[k][0])
    chain_kw: dict[str, Any] = {}
    if run['material']:
        chain_kw.update(material(run['material']))
    for k, v in params.items():
        kind = _field_kind(k)
        if kind is object:
            if isinstance(v, str):
                v = read_yaml(v)
            chain_kw[k] = [float(x) for x in v] if isinstance(v, (list, tuple)) else _coerce(k, v, float)
        else:
            chain_kw[k] = _coerce(k, v, kind)
    chain = ChainParams(**chain_kw).validate()
    d = run['duration']
    if not (isinstance(d, float) and math.isfinite(d) and d > 0):
        raise ParameterError(f'duration = {d!r} is not allowed: {RUN_FIELDS["duration"][2]}')
    if run['analysis'] not in ANALYSES:
        raise ParameterError(f'analysis = {run["analysis"]!r} is not allowed: one of {ANALYSES}')
    kv = run['kick_vertex']
    if not -1 <= kv < chain.n_vertices:
        raise ParameterError(f'kick_vertex = {kv!r} is not allowed: -1 (the middle) or in [0, {chain.n_vertices - 1}]')
    for i in run['disabled_vertices']:
        if not (isinstance(i, int) and 0 <= i < chain.n_vertices):
            raise ParameterError(f'disabled_vertices = {run["disabled_vertices"]!r} is not allowed: '
                                 f'indices in [0, {chain.n_vertices - 1}]')
    if not 0 <= run['rt_priority'] <= 99:
        raise ParameterError(f'rt_priority = {run["rt_priority"]!r} is not allowed: 0 (normal scheduling) or a '
                             'SCHED_FIFO priority in [1, 99]')
    for key, lo, strict in (('encoder_counts', 2, False), ('watchdog_timeout', 0.0, True), ('tick_timeout', 0.0, True),
                            ('tick_resend', 1e-3, False), ('camera_fps', 0.0, True), ('recovery_window', 0.0, True),
                            ('camera_metres_per_pixel', 0.0, True), ('camera_noise', 0.0, False)):
        if not (run[key] > lo if strict else run[key] >= lo) or not math.isfinite(run[key]):
            raise ParameterError(f'{key} = {run[key]!r} is not allowed: must be {">" if strict else ">="} {lo:g}')
    _check_controller(run)
    events = [_event(i, e, chain, d) for i, e in enumerate(schedule or [])]
    events.sort(key=lambda e: e.t)
    return Scenario(name, description, chain, run, events, source, paper)


def _check_controller(run: dict[str, Any]) -> None:
    """The controller's spec (its syntax; the file and its law are checked before a run starts, by
    ``sim_bridge.controller.check``) and its arguments: names, and values that travel as JSON."""
    try:
        check_spec(run['controller'])
    except ControllerError as exc:
        raise ParameterError(str(exc)) from None
    args = run['controller_args']
    for k, v in args.items():
        ok = isinstance(v, (int, float, str, bool)) or (isinstance(v, list) and all(
            isinstance(x, (int, float, str, bool)) for x in v))
        if not (isinstance(k, str) and k.isidentifier()) or not ok or (isinstance(v, float) and not math.isfinite(v)):
            raise ParameterError(f'controller_args.{k} = {v!r} is not allowed: a keyword (identifier) with a '
                                 'finite number, a string, a boolean or a list of them')
    if args and not run['controller']:
        raise ParameterError(f'controller_args = {args!r} is not allowed without a controller '
                             "(the paper's odd torque takes none)")


def _event(i: int, raw: Any, chain: ChainParams, duration: float) -> ScheduleEvent:
    return parse_event(raw, chain, duration, f'schedule[{i}]')


def parse_event(raw: Any, chain: ChainParams, duration: float, where: str) -> ScheduleEvent:
    """One schedule event ``{t, kick: {...}}`` or ``{t, set: {...}}``, checked against ``chain`` (its
    errors name ``where``): a scenario's, or one made live from outside (the bridge's RunEvent)."""
    if not isinstance(raw, dict) or 't' not in raw:
        raise ParameterError(f'{where} = {raw!r} is not allowed: a mapping with t and one of {SCHEDULE_ACTIONS}')
    t = _coerce(f'{where}.t', raw['t'], float)
    if not (math.isfinite(t) and 0 <= t <= duration):
        raise ParameterError(f'{where}.t = {t!r} is not allowed: must be in [0, duration = {duration}] s')
    kinds = [k for k in raw if k in SCHEDULE_ACTIONS]
    if len(kinds) != 1 or set(raw) - {'t', *SCHEDULE_ACTIONS}:
        raise ParameterError(f'{where} = {raw!r} is not allowed: exactly one of {SCHEDULE_ACTIONS} besides t')
    kind = kinds[0]
    args = dict(raw[kind] or {})
    if kind == 'kick':
        v = args.get('vertex')
        if not (isinstance(v, int) and 0 <= v < chain.n_vertices):
            raise ParameterError(f'{where}.kick.vertex = {v!r} is not allowed: in [0, {chain.n_vertices - 1}]')
        mode = args.get('mode', 'displacement')
        if mode not in ('impulse', 'displacement'):
            raise ParameterError(f"{where}.kick.mode = {mode!r} is not allowed: 'impulse' or 'displacement'")
        args = {'vertex': v, 'mode': mode, 'dx': _coerce(f'{where}.kick.dx', args.get('dx', 0.0), float),
                'dy': _coerce(f'{where}.kick.dy', args.get('dy', 0.0), float)}
    else:
        for k in args:
            if k not in SCHEDULE_SET_KEYS:
                raise ParameterError(f'{where}.set.{k} = {args[k]!r} is not allowed: settable keys are '
                                     f'{SCHEDULE_SET_KEYS}')
            args[k] = _coerce(f'{where}.set.{k}', args[k], float)
        chain.replace(**args).validate()
    return ScheduleEvent(t, kind, args)


def with_events(scn: Scenario, events: list[ScheduleEvent]) -> Scenario:
    """``scn`` with ``events`` (made live, during its run) in its schedule, in time order; a scheduled
    event at the same time stays first. What the analysis of the run needs to know of them."""
    if not events:
        return scn
    return dataclasses.replace(scn, schedule=sorted(list(scn.schedule) + list(events), key=lambda e: e.t))


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml'))


def load(name_or_path: str, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a scenario by name (shipped) or path (user file) and apply ``--set`` overrides."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f'{name_or_path}.yaml'
    if not path.is_file():
        raise ParameterError(f'scenario = {name_or_path!r} is not allowed: no such scenario file '
                             f'(shipped: {", ".join(list_scenarios())})')
    try:
        raw = read_yaml(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ParameterError(f'scenario file {path} is not valid YAML: {exc}'.splitlines()[0])
    if not isinstance(raw, dict):
        raise ParameterError(f'scenario file {path} is not allowed: must be a mapping')
    extra = set(raw) - {'name', 'description', 'parameters', 'schedule', 'paper'}
    if extra:
        key = sorted(extra)[0]
        raise ParameterError(f'{key} = {raw[key]!r} is not allowed: unknown top-level key '
                             '(name, description, paper, parameters, schedule)')
    params = dict(raw.get('parameters') or {})
    if isinstance(params.get('controller'), str) and params['controller']:
        params['controller'] = _resolve_controller(params['controller'], path.resolve().parent)
    params.update(overrides or {})
    if (overrides or {}).get('controller'):
        params['controller'] = _resolve_controller(str(overrides['controller']), Path.cwd())
    for key in [k for k in params if k.startswith(ARG_PREFIX)]:     # one controller argument (a sweep's --param)
        args = _coerce('controller_args', params.get('controller_args') or {}, dict)
        value = params.pop(key)
        args[key[len(ARG_PREFIX):]] = read_yaml(value) if isinstance(value, str) else value
        params['controller_args'] = args
    return build(str(raw.get('name', path.stem)), str(raw.get('description', '')), params,
                 raw.get('schedule') or [], str(path), str(raw.get('paper', '')))


def field_docs() -> dict[str, str]:
    """What each parameter is, with its unit: a run field's description (:data:`RUN_FIELDS`), a
    physics field's comment on its line of ``ChainParams`` (the code is the one place it is written)."""
    import inspect
    docs, above = {}, []
    for line in inspect.getsource(ChainParams).splitlines():
        comment = re.match(r'^    #\s*(.*)$', line)
        if comment:                                   # a comment block above a field documents it
            above.append(comment.group(1).strip())
            continue
        m = re.match(r'^    (\w+):[^#]*(?:#\s*(.+))?$', line)
        if m and m.group(1) in _CHAIN_FIELDS:
            docs[m.group(1)] = (m.group(2) or ' '.join(above)).strip()
        above = []
    docs.update({k: d for k, (_, _, d) in RUN_FIELDS.items()})
    return docs


def field_unit(name: str) -> str | None:
    """The SI unit of a parameter, the first ``[...]`` of its :func:`field_docs` ('tilt' -> 'rad'),
    or None where its doc gives none (a count, a flag, a ratio such as mu)."""
    m = re.search(r'\[([^\]]+)\]', field_docs().get(name, ''))
    return m.group(1) if m else None


def to_file(scn: Scenario) -> dict[str, Any]:
    """``scn`` as a complete scenario file (every parameter, defaults included, in SI units): what
    ``oddchain scenario NAME --yaml`` prints, for a user to copy and edit. Loading it gives ``scn``
    again (tested)."""
    params = scn.all_parameters()
    if not params['controller_args']:
        params.pop('controller_args')
    out: dict[str, Any] = {'name': scn.name}
    if scn.paper:
        out['paper'] = scn.paper
    out['description'] = scn.description
    out['parameters'] = params
    if scn.schedule:
        out['schedule'] = [{'t': e.t, e.kind: dict(e.args)} for e in scn.schedule]
    return out


class _FileDumper(yaml.SafeDumper):
    """A scenario file as the shipped ones are written: a long text as a folded block, a pair or list
    of numbers on one line."""


_FileDumper.add_representer(str, lambda d, v: d.represent_scalar('tag:yaml.org,2002:str', v,
                                                                 style='>' if len(v) > 80 else None))
_FileDumper.add_representer(tuple, lambda d, v: d.represent_sequence('tag:yaml.org,2002:seq', list(v),
                                                                     flow_style=True))


def to_yaml(scn: Scenario, title: str = '') -> str:
    """:func:`to_file` as YAML text, each parameter followed by a comment with its meaning and unit
    (:func:`field_docs`), and ``title`` as a first comment line."""
    docs, section, lines = field_docs(), '', [f'# {title}'] if title else []
    text = yaml.dump(to_file(scn), Dumper=_FileDumper, sort_keys=False, width=100, default_flow_style=None)
    for line in text.splitlines():
        top = re.match(r'^(\w+):', line)
        section = top.group(1) if top else section
        key = re.match(r'^  (\w+): ', line)
        if section == 'parameters' and key and docs.get(key.group(1)):
            line = f'{line}  # {docs[key.group(1)]}'
        lines.append(line)
    return '\n'.join(lines) + '\n'


def _resolve_controller(spec: str, base: Path) -> str:
    """A controller file named in a scenario file is found beside that file, one given with --set in
    the current directory: either way every process gets its absolute path."""
    try:
        return resolve(spec, base)
    except ControllerError as exc:
        raise ParameterError(str(exc)) from None


def parse_set(items: list[str]) -> dict[str, str]:
    """Parse ``--set key=value`` items."""
    out: dict[str, str] = {}
    for item in items:
        if '=' not in item:
            raise ParameterError(f'--set {item!r} is not allowed: expected key=value')
        k, v = item.split('=', 1)
        out[k.strip()] = v.strip()
    return out
