"""``oddchain sweep``: one scenario parameter over a list of values, each point an independent run.

* Values: ``--values 1e-3,2e-3`` or ``--range A B STEP`` (both ends included, SI units).
* Each completed point is appended at once to ``OUT/points.jsonl`` (one JSON object per line:
  the value, the run's summary); a sweep started again with the same OUT skips the values that
  are already there (resumable: nothing done is lost when a sweep is interrupted).
* ``--jobs J`` runs J points at the same time (separate processes; local transport only: DDS runs
  would share the same DDS domain and the same two cores).
* At the end ``OUT/table.csv`` and ``OUT/table.json`` hold one row per value, sorted, with the
  scalar observables of each run.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Optional

from sim_bridge.physics import ParameterError


def parse_values(values: Optional[str], rng: Optional[list[float]]) -> list[float]:
    if values and rng:
        raise ParameterError('--values and --range are not allowed together: give one of them')
    if values:
        try:
            out = [float(v) for v in values.split(',') if v.strip()]
        except ValueError:
            raise ParameterError(f'--values = {values!r} is not allowed: comma-separated numbers') from None
    elif rng:
        a, b, step = rng
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(step)) or step == 0 or (b - a) * step < 0:
            raise ParameterError(f'--range = {a} {b} {step} is not allowed: STEP must be non-zero and go from A to B')
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        out = [round(a + k * step, 12) for k in range(n)]
    else:
        raise ParameterError('sweep needs --values LIST or --range A B STEP')
    if not out:
        raise ParameterError('--values is empty')
    return out


def _run_point(scenario: str, overrides: dict[str, str], transport: str) -> dict:
    from .core.local_run import run_local
    from .core.scenario import load
    scn = load(scenario, overrides)
    if transport == 'local':
        return run_local(scn).summary
    from .dds_run import run_dds
    out = run_dds(scn, overrides, say=lambda s: None)
    for k in ('pids', 'launcher_events', 'trajectory_npz', 'log_dir'):
        out.pop(k, None)
    return out


def _key(v: float) -> str:
    return repr(float(v))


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
    done: dict[str, dict] = {}
    if points_file.is_file():
        for line in points_file.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue                            # a line cut by an interruption: that point runs again
            if row.get('param') == param and row.get('scenario') == scenario:
                done[_key(row['value'])] = row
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
            record(v, _run_point(scenario, dict(base, **{param: str(v)}), transport))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(_run_point, scenario, dict(base, **{param: str(v)}), transport): v for v in todo}
            for f in as_completed(futs):
                record(futs[f], f.result())
    rows = [done[_key(v)] for v in values]
    write_table(rows, param, out_dir)
    return rows


def write_table(rows: list[dict], param: str, out_dir: Path) -> None:
    flat = []
    for r in sorted(rows, key=lambda r: r['value']):
        s = r['summary']
        flat.append({param: r['value'], **{k: v for k, v in s.items() if isinstance(v, (int, float, bool, str))
                                          and k not in ('scenario', 'transport', 'clock')}})
    keys: list[str] = []
    for row in flat:
        keys += [k for k in row if k not in keys]
    with open(out_dir / 'table.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(flat)
    (out_dir / 'table.json').write_text(json.dumps(flat, indent=1))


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
    try:
        values = parse_values(args.values, args.range)
        base = parse_set(args.set or [])
        if args.duration is not None:
            base['duration'] = str(args.duration)
        out = Path(args.out or f'sweeps/{Path(args.scenario).stem}-{args.param}')
        rows = sweep(args.scenario, args.param, values, out, base, args.jobs, args.transport, bar)
    except ParameterError as exc:
        print(f'oddchain sweep: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(json.loads((out / 'table.json').read_text()), indent=1))
    else:
        print(f'{len(rows)} points -> {out / "table.csv"}, {out / "table.json"} (per-point runs: {out / "points.jsonl"})')
    return 0
