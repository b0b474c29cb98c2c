"""``oddchain sweep``: one scenario parameter over a list of values, each point an independent run.

* Values: ``--values 1e-3,2e-3`` or ``--range A B STEP`` (both ends included, SI units).
* Each completed point is appended at once to ``OUT/points.jsonl`` (one JSON object per line:
  the value, the run's summary); a sweep started again with the same OUT skips the values that
  are already there (resumable: nothing done is lost when a sweep is interrupted). A point whose
  run failed (its summary has an ``error``) is kept in the file but runs again on the next start.
* Ctrl-C (SIGINT) or SIGTERM stops the sweep: the points in progress are dropped (a DDS point cut
  short is not recorded as done), the completed ones are kept, and the exit code is 130 (143).
* ``--jobs J`` runs J points at the same time (worker processes that ignore SIGINT and are
  terminated when the sweep stops; local transport only: DDS runs would share the same DDS domain
  and the same two cores).
* At the end ``OUT/table.csv`` and ``OUT/table.json`` hold one row per value, sorted, with the
  scalar observables of each run.
* ``--protocol``: the paper's truss protocol instead of independent runs: one continuous run up
  from 0 through the positive values and one down from 0 through the negative ones, each value
  held ``--duration`` seconds (default 30) and analysed on its own (see :func:`protocol`).
"""
from __future__ import annotations

import csv
import json
import math
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Optional

from sim_bridge.physics import ParameterError

from .launcher import Interrupted, signal_exit_code, signal_name, worker_signals


def parse_values(values: Optional[str], rng: Optional[list[float]], param: str = '', unit: str = '') -> list[float]:
    """The sweep's values in SI units: ``--values`` (each may carry a unit, ``0.01bit``) or
    ``--range A B STEP``; with ``unit`` (``--unit``), the numbers given are in that unit
    (core/units.py: bit for the motor gains, deg for angles)."""
    from .core.units import number
    if values and rng:
        raise ParameterError('--values and --range are not allowed together: give one of them')
    if values:
        items = [v.strip() for v in values.split(',') if v.strip()]
        if unit:
            bad = [v for v in items if not _is_number(v)]
            if bad:
                raise ParameterError(f'--values = {values!r} is not allowed with --unit {unit}: plain numbers '
                                     f'(in {unit}), not {bad[0]!r}')
            items = [f'{v}{unit}' for v in items]
        try:
            out = [number(param or '--values', v) for v in items]
        except ParameterError as exc:             # name the option, and the item in the reason
            item, reason = str(exc).split(' is not allowed: ', 1)
            raise ParameterError(f'--values = {values!r} is not allowed: {item}: {reason}') from None
    elif rng:
        a, b, step = rng
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(step)) or step == 0 or (b - a) * step < 0:
            raise ParameterError(f'--range = {a} {b} {step} is not allowed: STEP must be non-zero and go from A to B')
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        out = [round(a + k * step, 12) for k in range(n)]
        if unit:
            out = [number(param, f'{v}{unit}') for v in out]
    else:
        raise ParameterError('sweep needs --values LIST or --range A B STEP')
    if not out:
        raise ParameterError('--values is empty')
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _run_point(scenario: str, overrides: dict[str, str], transport: str) -> dict:
    from .core.local_run import run_local
    from .core.scenario import load
    scn = load(scenario, overrides)
    if transport == 'local':
        return run_local(scn).summary
    from .dds_run import run_dds
    out = run_dds(scn, overrides, say=lambda s: None, keep_files=False,    # a failed point keeps its log_dir
                  return_interrupted=True)                                  # the sweep keeps what is done
    for k in ('pids', 'launcher_events'):
        out.pop(k, None)
    return out


def _point(args: tuple) -> tuple[float, dict]:
    """A pool worker's job: (value, summary) of one point."""
    value, scenario, overrides, transport = args
    return value, _run_point(scenario, overrides, transport)


def _key(v: float) -> str:
    return repr(float(v))


def kept_points(points_file: Path, scenario: str, param: str) -> dict[str, dict]:
    """The completed points of ``points_file`` for this scenario and parameter, by value (the last
    row of a value wins; rows of failed runs and lines cut by an interruption are left out)."""
    done: dict[str, dict] = {}
    if points_file.is_file():
        for line in points_file.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue                            # a line cut by an interruption: that point runs again
            if (row.get('param') == param and row.get('scenario') == scenario
                    and not row.get('summary', {}).get('error')):
                done[_key(row['value'])] = row
    return done


def sweep(scenario: str, param: str, values: list[float], out_dir: Path, base: dict[str, str],
          jobs: int = 1, transport: str = 'local', progress=None) -> list[dict]:
    from .core.scenario import load
    if jobs < 1:
        raise ParameterError(f'--jobs = {jobs} is not allowed: >= 1')
    if jobs > 1 and transport != 'local':
        raise ParameterError(f'--jobs = {jobs} is not allowed with --transport {transport}: DDS points run one at a time')
    for v in values[:1] + values[-1:]:             # refuse a bad parameter or value before any run
        load(scenario, dict(base, **{param: str(v)}))
    out_dir.mkdir(parents=True, exist_ok=True)
    points_file = out_dir / 'points.jsonl'
    done = kept_points(points_file, scenario, param)
    todo = [v for v in values if _key(v) not in done]
    total, finished = len(values), len(values) - len(todo)
    t0 = time.monotonic()
    if progress:
        progress(finished, total, 0.0, len(done))

    def record(v: float, summary: dict) -> None:
        nonlocal finished
        row = {'scenario': scenario, 'param': param, 'value': v, 'summary': summary}
        with open(points_file, 'a') as fh:
            fh.write(json.dumps(row, default=float) + '\n')
            fh.flush()
        done[_key(v)] = row
        finished += 1
        if progress:
            progress(finished, total, time.monotonic() - t0, len(done))

    if jobs == 1:
        for v in todo:
            summary = _run_point(scenario, dict(base, **{param: str(v)}), transport)
            stopped = summary.pop('interrupted', '')       # a DDS run: its launcher took the signal
            if not (stopped and summary.get('error')):      # a point cut short is not done
                record(v, summary)
            if stopped:
                raise Interrupted(stopped)
    else:
        jobs_args = [(v, scenario, dict(base, **{param: str(v)}), transport) for v in todo]
        with multiprocessing.Pool(jobs, initializer=worker_signals) as pool:   # leaving it terminates them
            for v, summary in pool.imap_unordered(_point, jobs_args):
                record(v, summary)
    rows = [done[_key(v)] for v in values]
    write_table(rows, param, out_dir)
    return rows


def write_table(rows: list[dict], param: str, out_dir: Path) -> None:
    flat = []
    for r in sorted(rows, key=lambda r: r['value']):
        s = r['summary']
        flat.append({param: r['value'], **{k: v for k, v in s.items() if k not in ('scenario', 'transport', 'clock')}})
    write_rows(flat, out_dir, param)


def write_rows(rows: list[dict], out_dir: Path, param: str = '') -> None:
    """OUT/table.csv (the scalar columns, in order of first appearance), OUT/table.json and, with the
    swept ``param``, the figure OUT/sweep.png (:func:`plot_rows`)."""
    flat = [{k: v for k, v in r.items() if isinstance(v, (int, float, bool, str))} for r in rows]
    keys: list[str] = []
    for row in flat:
        keys += [k for k in row if k not in keys]
    with open(out_dir / 'table.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(flat)
    (out_dir / 'table.json').write_text(json.dumps(flat, indent=1))
    if param:
        (out_dir / FIGURE).unlink(missing_ok=True)          # an earlier run's
        plot_rows(flat, param, out_dir / FIGURE)


#: The sweep's figure, beside its table.
FIGURE = 'sweep.png'
#: Columns that say how a run went rather than what it found: not drawn.
BOOKKEEPING = frozenset({
    'sim_time_s', 'wall_time_s', 'ticks', 'n_vertices', 'kicks', 'integrator_steps', 'processes', 't_start_s',
    'tick_timeouts', 'tick_resends', 'watchdog_events', 'parameter_pushes', 'parameter_push_failures',
    'bridge_cpu_s', 'rt_priority', 'launcher_exit_code', 'overruns', 'torques_delivered_fraction'})
MAX_PANELS = 12


def _number(v) -> Optional[float]:
    return float(v) if isinstance(v, (int, float)) and (isinstance(v, bool) or math.isfinite(v)) else None


def figure_columns(rows: list[dict], param: str) -> list[str]:
    """The columns the sweep's figure draws: numeric (or boolean) observables that take more than one
    value over the sweep, in table order, at most MAX_PANELS; not the swept parameter, the protocol's
    branch or the run's bookkeeping."""
    cols: list[str] = []
    for row in rows:
        cols += [k for k in row if k not in cols and k not in (param, 'branch') and k not in BOOKKEEPING]
    return [k for k in cols if all(isinstance(r.get(k), (int, float)) or r.get(k) is None for r in rows)
            and len({_number(r.get(k)) for r in rows} - {None}) > 1][:MAX_PANELS]


def plot_rows(rows: list[dict], param: str, path: Path) -> Optional[Path]:
    """Each column of :func:`figure_columns` against the swept parameter, one panel each (booleans drawn
    as no/yes), one line per protocol branch. Returns the figure's path, or None when no observable
    changes over the sweep."""
    cols = figure_columns(rows, param)
    if not cols:
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ncol = min(3, len(cols))
    nrow = math.ceil(len(cols) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.8 * nrow), squeeze=False)
    from matplotlib.ticker import MaxNLocator
    branches = sorted({r.get('branch', '') for r in rows})
    whole = all(isinstance(r[param], int) and not isinstance(r[param], bool) for r in rows)   # n_vertices, seeds
    from .core.scenario import field_unit
    unit = field_unit(param)
    xlabel = f'{param} [{unit}]' if unit else param           # the table's SI unit (--unit is for the input)
    for ax, col in zip(axes.flat, cols):
        if whole:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        for b in branches:
            pts = sorted((r[param], _number(r.get(col))) for r in rows if r.get('branch', '') == b
                         and _number(r.get(col)) is not None)
            if pts:
                ax.plot(*zip(*pts), 'o-', ms=3, label=b or None)
        if all(isinstance(r.get(col), bool) for r in rows if r.get(col) is not None):
            ax.set_yticks([0, 1], ['no', 'yes'])
        ax.set_title(col, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if branches != ['']:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(cols):]:
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main_args(args) -> int:
    from .core.scenario import parse_set

    def bar(done, total, elapsed, _n):
        if not sys.stderr.isatty():
            return
        width = 30
        fill = int(width * done / max(total, 1))
        eta = f', {elapsed / max(done, 1) * (total - done):.0f} s left' if done and elapsed else ''
        sys.stderr.write(f'\r  [{"#" * fill}{"." * (width - fill)}] {done}/{total} points{eta}   ')
        if done == total:
            sys.stderr.write('\n')
        sys.stderr.flush()
    out = Path(args.out or f'sweeps/{Path(args.scenario).stem}-{args.param}')
    try:
        values = parse_values(args.values, args.range, args.param, args.unit or '')
        base = parse_set(args.set or [])
        if args.duration is not None:
            base['duration'] = str(args.duration)
        if args.protocol:
            if args.transport != 'local':
                raise ParameterError(f'--transport {args.transport} is not allowed with --protocol: local only')
            base.pop('duration', None)
            rows = protocol(args.scenario, args.param, values, out, base,
                            args.duration if args.duration is not None else 30.0,
                            lambda d, t: bar(d, t, 0.0, 0))
        else:
            rows = sweep(args.scenario, args.param, values, out, base, args.jobs, args.transport, bar)
    except ParameterError as exc:
        print(f'oddchain sweep: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:          # Ctrl-C, or SIGTERM (cli.main raises Interrupted for it)
        name = signal_name(exc)
        if args.protocol:
            kept = f'the finished branches are kept in {out / "protocol.jsonl"}'
        else:
            n = len(kept_points(out / 'points.jsonl', args.scenario, args.param))
            kept = f'{n} completed point{" is" if n == 1 else "s are"} kept in {out / "points.jsonl"}'
        print(f'\noddchain sweep: interrupted ({name}): {kept}; the same command goes on from there',
              file=sys.stderr)
        return signal_exit_code(name)
    if args.json:
        print(json.dumps(json.loads((out / 'table.json').read_text()), indent=1))
    else:
        fig = out / FIGURE
        print(f'{len(rows)} points -> {out / "table.csv"}, {out / "table.json"}'
              + (f', figure {fig}' if fig.is_file() else '') + f' (per-point runs: {out / "points.jsonl"})')
    return 0


# ---------------------------------------------------------------------------- the paper's protocol
def protocol_branches(values: list[float]) -> dict[str, list[float]]:
    """Up from 0 through the positive values, down from 0 through the negative ones (paper Fig. 3)."""
    up = [0.0] + sorted(v for v in values if v > 0)
    down = [0.0] + sorted((v for v in values if v < 0), reverse=True)
    return {k: b for k, b in (('up', up), ('down', down)) if len(b) > 1}


def protocol(scenario: str, param: str, values: list[float], out_dir: Path, base: dict[str, str],
             hold: float, progress=None) -> list[dict]:
    """One continuous run per branch: ``param`` stepped every ``hold`` seconds by scheduled ``set``
    events (the state carries over, as on the real truss), each hold analysed on its own second
    half. Local transport. Finished branches are kept in OUT/protocol.jsonl (resumable)."""
    from .core.analysis import Trajectory, generic_observables, truss_observables
    from .core.local_run import encoder_count_rad, run_local, running_motors, tau_max_series
    from .core.scenario import SCHEDULE_SET_KEYS, ScheduleEvent, load
    if param not in SCHEDULE_SET_KEYS:
        raise ParameterError(f'--param {param} is not allowed with --protocol: one of {SCHEDULE_SET_KEYS}')
    if not (math.isfinite(hold) and hold > 0):
        raise ParameterError(f'--duration = {hold!r} is not allowed with --protocol: the hold per value, > 0 s')
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / 'protocol.jsonl'
    done = {}
    if log.exists():                  # branches of this scenario and parameter (a folder may hold others)
        for line in log.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if r.get('scenario', scenario) == scenario and r.get('param', param) == param:
                    done[r['branch']] = r['rows']
    for v in values[:1] + values[-1:]:             # refuse a bad parameter or value before any run
        load(scenario, dict(base, **{param: str(v)}))
    try:                                            # the start of every branch, which the user did not give
        load(scenario, dict(base, **{param: '0.0'}))
    except ParameterError as exc:
        raise ParameterError(f'{exc} (each --protocol branch starts from {param} = 0)') from None
    branches = protocol_branches(values)
    rows: list[dict] = []
    for i, (name, seq) in enumerate(branches.items()):
        if name in done and [r.get(param) for r in done[name]] == seq:
            rows += done[name]
            continue
        scn = load(scenario, dict(base, **{param: str(seq[0]), 'duration': str(hold * len(seq))}))
        scn.schedule = sorted(scn.schedule + [ScheduleEvent(k * hold, 'set', {param: v}) for k, v in enumerate(seq)
                                              if k > 0], key=lambda e: e.t)
        res = run_local(scn)
        tr = res.recording.trajectory(scn.chain.chain_direction)
        b = scn.chain.mean_b + scn.chain.digital_stiffness
        motors = running_motors(scn, res.has_hinge)
        bound = tau_max_series(scn, tr.t)
        count = encoder_count_rad(scn)
        branch_rows = []
        for k, v in enumerate(seq):
            s = (tr.t >= k * hold - 1e-9) & (tr.t < (k + 1) * hold - 1e-9)
            seg = Trajectory(tr.t[s], tr.positions[s], tr.dtheta[s], tr.torques[s], tr.chain_direction, tr.source)
            ko = v if param == 'ko' else scn.chain.ko
            obs = truss_observables(seg, b, scn.chain.mean_gamma, ko) if scn.analysis == 'truss' \
                else generic_observables(seg, bound[s], motors, count)
            branch_rows.append({'branch': name, param: v, 't_start_s': k * hold, **obs})
        with open(log, 'a') as fh:
            fh.write(json.dumps({'branch': name, 'scenario': scenario, 'param': param, 'rows': branch_rows}) + '\n')
        rows += branch_rows
        if progress:
            progress(i + 1, len(branches))
    write_rows(rows, out_dir, param)
    return rows
