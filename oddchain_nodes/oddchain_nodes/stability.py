"""``oddchain stability SCENARIO``: is the rest state of a standing chain on a rail stable, and up to which ko?

How it fits: the scenario is run locally (the engine, as ``oddchain run --transport local``) for
``--settle`` seconds at ``--from-ko``; its final shape starts a root solve for the equilibrium in the
second, rigid-arm model (``sim_bridge/physics/standing.py``), whose eigenvalues say whether that rest
state is stable. With ``--ko-range`` the equilibrium is followed up and down in ko from there (each
solve starting from the last shape) and the first ko at which it turns unstable is reported; ``--plot``
draws the leading eigenvalue against ko. The report's walker section uses :func:`settle_and_scan`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
from typing import Optional, Sequence

import numpy as np

from sim_bridge.physics import ParameterError

from .core.local_run import final_angles, run_local
from .core.scenario import Scenario, load, parse_set

DEFAULT_SETTLE = 60.0           # [s] engine run whose final shape starts the root solve
MAX_KO_POINTS = 2000


def settle_and_scan(scn: Scenario, from_ko: float, ko_grid: Sequence[float] = (), settle: float = DEFAULT_SETTLE):
    """(rows, start_row): the equilibrium near the shape the engine reaches at ``from_ko`` after ``settle``
    seconds, followed through the ko of ``ko_grid`` above and below ``from_ko`` (rows in increasing ko,
    the start included)."""
    from sim_bridge.physics.standing import stability_scan
    _refuse_controller(scn)
    chain = scn.chain.replace(ko=float(from_ko))
    run = run_local(dataclasses.replace(scn, chain=chain, run=dict(scn.run, duration=float(settle)), schedule=[]))
    if run.error:
        raise ParameterError(f'--settle run at ko = {from_ko:g} failed: {run.error}')
    on = [i not in scn.run['disabled_vertices'] for i in range(chain.n_vertices)]
    start = stability_scan(chain, [from_ko], final_angles(run.recording), on)[0]
    up = [k for k in ko_grid if k > from_ko]
    down = [k for k in ko_grid if k < from_ko][::-1]
    if not start.converged:
        return [start], start
    rows = stability_scan(chain, sorted(up), start.dtheta, on)
    below = stability_scan(chain, down, start.dtheta, on)[::-1]
    return below + [start] + rows, start


def _ko_grid(rng: Optional[Sequence[float]]) -> list[float]:
    if not rng:
        return []
    a, b, step = rng
    for name, v in (('A', a), ('B', b), ('STEP', step)):
        if not math.isfinite(v):
            raise ParameterError(f'--ko-range {name} = {v!r} is not allowed: must be finite [N m/rad]')
    if step <= 0 or b <= a:
        raise ParameterError(f'--ko-range = {a:g} {b:g} {step:g} is not allowed: needs A < B and STEP > 0 [N m/rad]')
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    if n > MAX_KO_POINTS:
        raise ParameterError(f'--ko-range = {a:g} {b:g} {step:g} is not allowed: {n} points, at most {MAX_KO_POINTS}')
    return [round(a + i * step, 12) for i in range(n)]


def _row(r) -> dict:
    return {'ko_nm_per_rad': r.ko, 'converged': r.converged,
            'growth_rate_per_s': r.leading.real if r.converged else None,
            'frequency_hz': abs(r.leading.imag) / (2 * math.pi) if r.converged else None,
            'dtheta_rad': [float(x) for x in r.dtheta]}


def _refuse_controller(scn: Scenario) -> None:
    if scn.run['controller']:
        raise ParameterError(f"controller = {scn.run['controller']!r} is not allowed here: the rigid-arm model "
                             "linearises the paper's odd torque law, not a user's controller")


def main_args(args) -> int:
    from sim_bridge.physics.standing import StandingChain, onset
    overrides = parse_set(args.set or [])
    scn = load(args.scenario, overrides)
    StandingChain(scn.chain)                      # refuses a setup outside the model, by field
    _refuse_controller(scn)
    from_ko = scn.chain.ko if args.from_ko is None else float(args.from_ko)
    if not math.isfinite(from_ko):
        raise ParameterError(f'--from-ko = {from_ko!r} is not allowed: must be finite [N m/rad]')
    settle = DEFAULT_SETTLE if args.settle is None else float(args.settle)
    if not (math.isfinite(settle) and settle > 0):
        raise ParameterError(f'--settle = {settle!r} is not allowed: must be > 0 [s]')
    grid = _ko_grid(args.ko_range)
    if not args.json:
        then = f', then following it over {len(grid)} ko values' if grid else ''
        print(f'settling {scn.name} for {settle:g} s at ko = {from_ko * 1e3:g} mN m/rad{then}', file=sys.stderr)
    rows, start = settle_and_scan(scn, from_ko, grid, settle)
    out = {'scenario': scn.name, 'from_ko_nm_per_rad': from_ko, 'settle_s': settle,
           'equilibrium_found': start.converged, 'start': _row(start),
           'stable': bool(start.converged and start.leading.real < 0)}
    if grid:
        o = onset(rows) if start.converged else None
        out.update(rows=[_row(r) for r in rows], onset_ko_nm_per_rad=o[0] if o else None,
                   onset_frequency_hz=o[1] / (2 * math.pi) if o else None)
    if args.plot and grid and start.converged:
        _plot(rows, from_ko, out.get('onset_ko_nm_per_rad'), args.plot, scn.name)
        out['plot'] = str(args.plot)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0 if start.converged else 1
    if not start.converged:
        print(f'{scn.name}: no rest state near the shape of the {settle:g} s run at ko = {from_ko * 1e3:g} '
              'mN m/rad (the chain may not come to rest there: start from a ko where it does, --from-ko)')
        return 1
    s = out['start']
    print(f'{scn.name}: rest state at ko = {from_ko * 1e3:g} mN m/rad, dtheta = '
          + ' '.join(f'{d:+.3f}' for d in s['dtheta_rad']) + ' rad')
    print(f'  leading eigenvalue: growth rate {s["growth_rate_per_s"]:+.4f} /s, frequency {s["frequency_hz"]:.3f} Hz'
          f' -> {"stable" if out["stable"] else "UNSTABLE"}')
    if grid:
        o = out['onset_ko_nm_per_rad']
        print(f'  followed over ko = {grid[0] * 1e3:g} ... {grid[-1] * 1e3:g} mN m/rad: ' +
              (f'turns unstable at ko = {o * 1e3:.2f} mN m/rad ({out["onset_frequency_hz"]:.3f} Hz)' if o
               else 'no crossing to instability'))
        lost = [r['ko_nm_per_rad'] for r in out['rows'] if not r['converged']]
        if lost:
            print(f'  equilibrium lost at {len(lost)} ko values (from {min(lost) * 1e3:g} mN m/rad)')
    if args.plot and grid:
        print(f'  plot: {args.plot}')
    return 0


def draw_leading(ax, ko, re, im, marks, ylabel: str) -> None:
    """The leading eigenvalue against ko on ``ax`` (also the report's walker figure): ``ko`` [N m/rad],
    ``re`` [1/s], ``im`` = |Im| [rad/s]; ``marks``: (ko [N m/rad], label, colour) drawn as dotted lines."""
    k = np.asarray(ko, float) * 1e3
    ax.plot(k, re, '-', color='tab:red', label='growth rate Re lambda [1/s]')
    ax.plot(k, im, '--', color='tab:blue', label='|Im lambda| [rad/s]')
    ax.axhline(0, color='grey', lw=0.5)
    for x, label, colour in marks:
        ax.axvline(x * 1e3, color=colour, ls=':', label=label)
    ax.set_xlabel('non-reciprocity ko [mN m/rad]')
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)


def _plot(rows, from_ko: float, onset_ko: Optional[float], path, name: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ok = [r for r in rows if r.converged]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    marks = [(from_ko, 'settled at', 'k')]
    if onset_ko:
        marks.append((onset_ko, f'onset {onset_ko * 1e3:.2f} mN m/rad', 'tab:red'))
    draw_leading(ax, [r.ko for r in ok], [r.leading.real for r in ok], [abs(r.leading.imag) for r in ok], marks,
                 'leading eigenvalue of the rest state')
    ax.set_title(f'{name}: linear stability (rigid-arm model)', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
