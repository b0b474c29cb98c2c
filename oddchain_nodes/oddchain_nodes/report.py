"""``oddchain report OUT_DIR``: rerun the paper's experiments and set our numbers beside the paper's.

What it runs (``--transport local``: the same engine and torque law as the DDS emulation, which
the lockstep tests show to agree to 1e-9 rad; sweeps of hundreds of runs stay in seconds):

* truss (Fig. 3): for B = 20, 8.5 and 6.8 mN m/rad, the onset ko_c by bisection on "snapping",
  the snapping frequency on a ko grid, the exponent of omega ~ (ko - ko_c)^beta fitted close to
  onset, and the collapse of omega Gamma/B vs ko/B; the phase diagram in (ko, strain) for B = 20.
* buckled chain (Fig. 1): one recorded run analysed from its MCAP recording like a lab run
  (Fourier modes a_1/a_2 and their phase, torque kymograph, the analyze plots).
* one-way waves (Fig. 2): the 22-vertex chain kicked in the middle for both signs of ko.

Not built yet (listed in the report itself): crawler, walker, digger and kick-recovery figures.

Results are cached in OUT_DIR/results.json keyed by the settings and the code revision; a second
run with ``--reuse`` only rewrites the figures and the Markdown.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .core.local_run import run_local
from .core.scenario import load

CEP_KO_C_OVER_B = 1 / (2 * math.sqrt(5))       # paper Methods Sec. 2: critical exceptional point
PAPER_EXPONENT = 0.5                            # omega ~ sqrt(ko - ko_c)
TRUSS_MATERIALS = (('silicone', 20e-3), ('digital-8.5', 8.5e-3), ('digital-6.8', 6.8e-3))
TRUSS_DURATION = '30'                           # [s], as in the paper's protocol (30 s per ko)
ONSET_RESOLUTION = 1e-3                         # bisection stops at this width in ko/B
EXPONENT_DELTAS = (0.01, 0.02, 0.04, 0.08)      # ko/B - ko_c/B used for the exponent fit
KO_GRID = [round(0.10 + 0.02 * i, 2) for i in range(21)]         # ko/B from 0.10 to 0.50
STRAINS = (0.01, 0.02, 0.04, 0.06, 0.08)
WAVE_KO = 0.034                                 # [N m/rad], paper Methods "Unbuckled chain"
NOT_BUILT = ('crawler speed and gait switch vs ko (Fig. 4a-d)', 'walker velocity vs tilt phi (Fig. 4g-h)',
             'digger hole width for both signs of ko (Fig. 4f)', 'recovery of the limit cycle after kicks')


def _truss(material: str, ko_over_b: float, b: float, strain: float = 0.04) -> dict:
    return run_local(load('truss', {'material': material, 'ko': str(ko_over_b * b), 'strain': str(strain),
                                    'duration': TRUSS_DURATION})).summary


def truss_series(material: str, b: float, tick: Callable[[], None]) -> dict:
    def snaps(r: float) -> bool:
        tick()
        return bool(_truss(material, r, b)['snapping'])
    lo, hi = 0.10, 0.50
    if snaps(lo) or not snaps(hi):
        raise RuntimeError(f'truss {material}: no static-to-snapping transition in ko/B in [{lo}, {hi}]')
    while hi - lo > ONSET_RESOLUTION:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if snaps(mid) else (mid, hi)
    ko_c = 0.5 * (lo + hi)
    grid = []
    for r in KO_GRID:
        tick()
        s = _truss(material, r, b)
        grid.append({'ko_over_b': r, 'ko_nm_per_rad': r * b, 'snapping': bool(s['snapping']),
                     'snap_frequency_hz': s['snap_frequency_hz'], 'omega_gamma_over_b': s['omega_gamma_over_b']})
    om = []
    for d in EXPONENT_DELTAS:
        tick()
        om.append(_truss(material, ko_c + d, b)['omega_gamma_over_b'])
    exponent, amp = float('nan'), 0.0
    if all(o > 0 for o in om):         # all snap: fit the exponent, and the sqrt law's amplitude
        x, y = np.log(EXPONENT_DELTAS), np.log(om)
        exponent = float(np.polyfit(x, y, 1)[0])
        amp = float(np.exp(np.mean(y - PAPER_EXPONENT * x)))
    return {'material': material, 'hinge_stiffness': b, 'ko_c_over_b': ko_c, 'ko_c_nm_per_rad': ko_c * b,
            'exponent': exponent, 'sqrt_law_amplitude': amp, 'grid': grid,
            'exponent_points': [{'delta': d, 'omega_gamma_over_b': o} for d, o in zip(EXPONENT_DELTAS, om)]}


def phase_diagram(tick: Callable[[], None]) -> list[dict]:
    material, b = TRUSS_MATERIALS[0]
    out = []
    for strain in STRAINS:
        for r in KO_GRID[:16]:
            tick()
            s = _truss(material, r, b, strain)
            out.append({'strain': strain, 'ko_over_b': r, 'snapping': bool(s['snapping']),
                        'omega_gamma_over_b': s['omega_gamma_over_b']})
    return out


def buckled_chain(out_dir: Path, tick: Callable[[], None]) -> dict:
    from .core.mcap_io import read_recording
    from .core.recording_analysis import analyze, public, write_plots
    from .dds_run import run_metadata
    from .local_record import record_local
    scn = load('buckled-chain', {})
    tick()
    res = run_local(scn)
    path = out_dir / 'buckled-chain.mcap'
    record_local(path, scn, res, run_metadata(scn, {}, 'lockstep'))
    result = analyze(read_recording(path))
    figs = [p.name for p in write_plots(result, out_dir / 'buckled-chain')]
    modes = result['_modes']
    w = result['_trajectory'].window()
    a1, a2 = modes[w, 0] - modes[w, 0].mean(), modes[w, 1] - modes[w, 1].mean()
    f1, f2 = np.fft.rfft(a1 * np.hanning(len(a1))), np.fft.rfft(a2 * np.hanning(len(a2)))
    k = int(np.argmax(np.abs(f1[1:]))) + 1
    phase = float(np.degrees(np.angle(f2[k] / f1[k])))
    pub = public(result)
    return {'analysis': pub, 'a1_a2_phase_deg': phase, 'figures': figs, 'recording': path.name}


def waves(tick: Callable[[], None]) -> dict:
    out = {}
    for ko in (WAVE_KO, -WAVE_KO):
        tick()
        res = run_local(load('wave', {'ko': str(ko)}))
        out[f'{ko:+.3f}'] = {'summary': {k: v for k, v in res.summary.items() if k.startswith('wave') or k == 'kick_vertex'},
                             'dtheta': np.asarray(res.recording.dtheta).tolist(), 't': list(res.recording.t)}
    return out


# ---------------------------------------------------------------------------- figures
def _plots(results: dict, out_dir: Path) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        names.append(name)

    def truss_curves(ax, x, y, style, label):
        # One curve per hinge stiffness, over the snapping points of its ko grid.
        for s in results['truss']:
            g = [p for p in s['grid'] if p['snapping']]
            ax.plot([x(p) for p in g], [y(p) for p in g], style, label=label(s))

    fig, ax = plt.subplots(figsize=(6, 4))
    truss_curves(ax, lambda p: p['ko_nm_per_rad'] * 1e3, lambda p: p['snap_frequency_hz'], 'o-',
                 lambda s: f'B = {s["hinge_stiffness"] * 1e3:g} mN m/rad (ko_c = {s["ko_c_nm_per_rad"] * 1e3:.2f})')
    ax.set_xlabel('non-reciprocity ko [mN m/rad]')
    ax.set_ylabel('snapping frequency [Hz]')
    ax.set_title('truss: snapping frequency vs ko (Fig. 3)', fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'truss_frequency_vs_ko.png')

    fig, ax = plt.subplots(figsize=(6, 4))
    truss_curves(ax, lambda p: p['ko_over_b'], lambda p: p['omega_gamma_over_b'], 'o',
                 lambda s: f'B = {s["hinge_stiffness"] * 1e3:g} mN m/rad')
    s0 = results['truss'][0]
    x = np.linspace(s0['ko_c_over_b'], KO_GRID[-1], 200)
    ax.plot(x, s0['sqrt_law_amplitude'] * np.sqrt(x - s0['ko_c_over_b']), 'k-', lw=1,
            label=f'A (ko/B - {s0["ko_c_over_b"]:.3f})^0.5')
    ax.axvline(CEP_KO_C_OVER_B, color='r', ls='--', lw=1, label='CEP theory 1/(2 sqrt 5) = 0.224')
    ax.set_xlabel('ko / B')
    ax.set_ylabel('omega Gamma / B')
    ax.set_title('truss: collapse of all hinge stiffnesses', fontsize=10)
    ax.legend(fontsize=8)
    save(fig, 'truss_collapse.png')

    fig, ax = plt.subplots(figsize=(6, 4))
    pd = results['phase_diagram']
    for snap, style, lab in ((False, dict(marker='s', color='tab:blue'), 'static (polarised)'),
                             (True, dict(marker='o', color='tab:red'), 'self-snapping')):
        pts = [p for p in pd if p['snapping'] == snap]
        ax.scatter([p['ko_over_b'] for p in pts], [p['strain'] for p in pts], label=lab, s=25, **style)
    ax.axvline(CEP_KO_C_OVER_B, color='k', ls='--', lw=1, label='ko_c/B = 0.224 (theory)')
    ax.set_xlabel('ko / B')
    ax.set_ylabel('strain dl / (3 l0)')
    ax.set_title('truss phase diagram (B = 20 mN m/rad)', fontsize=10)
    ax.legend(fontsize=8, loc='upper center', bbox_to_anchor=(0.5, -0.18), ncol=3)
    save(fig, 'truss_phase_diagram.png')

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, (key, wv) in zip(axes, results['waves'].items()):
        d = np.asarray(wv['dtheta'])
        t = np.asarray(wv['t'])
        lim = float(np.max(np.abs(d))) or 1.0
        im = ax.imshow(d.T, aspect='auto', origin='lower', cmap='RdBu_r', vmin=-lim, vmax=lim,
                       extent=(t[0], t[-1], -0.5, d.shape[1] - 0.5))
        ax.set_xlabel('time t [s]')
        ax.set_title(f'ko = {float(key) * 1e3:+.0f} mN m/rad: direction {wv["summary"]["wave_direction"]:+d}',
                     fontsize=9)
    axes[0].set_ylabel('vertex index')
    fig.colorbar(im, ax=axes, label='dtheta [rad]')
    fig.savefig(out_dir / 'waves_kymograph.png', dpi=110)
    plt.close(fig)
    names.append('waves_kymograph.png')
    return names


def _rel(ours: float, paper: float) -> str:
    return f'{(ours - paper) / paper * 100:+.1f} %' if paper else 'n/a'


def write_markdown(results: dict, out_dir: Path) -> Path:
    L = ['# oddchain: the paper\'s experiments, rerun', '',
         f'Code revision `{results["revision"]}`; runs took {results["wall_s"]:.0f} s '
         f'({results["runs"]} runs, `--transport local`). Regenerate with `./oddchain report {out_dir}`.', '',
         '## Truss (Fig. 3): self-snapping through the critical exceptional point', '',
         '| hinge B [mN m/rad] | quantity | paper | ours | relative difference |', '|---|---|---|---|---|']
    for s in results['truss']:
        b = s['hinge_stiffness'] * 1e3
        L.append(f'| {b:g} | onset ko_c / B | {CEP_KO_C_OVER_B:.4f} (theory) | {s["ko_c_over_b"]:.4f} | '
                 f'{_rel(s["ko_c_over_b"], CEP_KO_C_OVER_B)} |')
        L.append(f'| {b:g} | exponent of omega ~ (ko - ko_c)^beta | {PAPER_EXPONENT} | {s["exponent"]:.3f} | '
                 f'{_rel(s["exponent"], PAPER_EXPONENT)} |')
    L += ['', 'Onset by bisection on "snapping" to a width of 0.001 in ko/B, 30 s runs; exponent fitted to '
          f'omega Gamma/B at ko/B - ko_c/B = {", ".join(map(str, EXPONENT_DELTAS))}. Motor torques are held '
          'for each 10 ms tick (zero-order hold), which the paper\'s continuous theory does not have.', '',
          '![frequency](truss_frequency_vs_ko.png)', '', '![collapse](truss_collapse.png)', '',
          '![phase diagram](truss_phase_diagram.png)', '']
    bc = results['buckled_chain']
    a = bc['analysis']
    L += ['## Buckled 12-vertex chain (Fig. 1)', '',
          '| quantity | paper | ours |', '|---|---|---|',
          f'| persistent snapping | yes | {"yes" if a.get("snapping") else "no"} |',
          f'| dominant frequency of the centre of mass [Hz] | not stated | {a.get("dominant_frequency_hz", 0):.3f} |',
          f'| a_1, a_2 rms (dominant modes) | a_1, a_2 dominate | '
          f'{", ".join(f"{x:.3g}" for x in a.get("mode_rms", []))} |',
          f'| phase of a_2 relative to a_1 | out of phase | {bc["a1_a2_phase_deg"]:+.0f} deg |', '',
          f'Analysed from its MCAP recording (`{bc["recording"]}`) like a lab recording; figures in '
          '`buckled-chain/`: ' + ', '.join(f'[{f}](buckled-chain/{f})' for f in bc['figures']), '',
          '![torques](buckled-chain/kymograph_torques.png)', '']
    L += ['## One-way waves in the 22-vertex chain (Fig. 2)', '',
          '| ko [mN m/rad] | wave direction | travel [vertices] | asymmetry (R - L)/(R + L) |', '|---|---|---|---|']
    for key, wv in results['waves'].items():
        s = wv['summary']
        L.append(f'| {float(key) * 1e3:+.0f} | {s["wave_direction"]:+d} | {s["wave_travel_vertices"]:+.2f} | '
                 f'{s["wave_asymmetry"]:+.2f} |')
    L += ['', 'Paper: the bending travels one way and the way is set by the sign of ko. Kick: middle vertex '
          '(11), 5 mm at t = 0.', '', '![waves](waves_kymograph.png)', '',
          '## Not built yet', ''] + [f'* {x}' for x in NOT_BUILT] + ['']
    path = out_dir / 'report.md'
    path.write_text('\n'.join(L))
    return path


def main_args(args) -> int:
    from .dds_run import git_revision
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = out_dir / 'results.json'
    rev = git_revision()
    results = None
    if args.reuse and cache.is_file():
        results = json.loads(cache.read_text())
        print(f'oddchain report: reusing {cache} (revision {results.get("revision")})', file=sys.stderr)
    if results is None:
        t0 = time.monotonic()
        runs = [0]

        def tick():
            runs[0] += 1
            if runs[0] % 10 == 0:
                print(f'\r  {runs[0]} runs, {time.monotonic() - t0:.0f} s', end='', file=sys.stderr, flush=True)
        truss = []
        for mat, b in TRUSS_MATERIALS:
            print(f'truss {mat} (B = {b * 1e3:g} mN m/rad): onset, frequencies, exponent', file=sys.stderr)
            truss.append(truss_series(mat, b, tick))
        print('\ntruss phase diagram (ko, strain)', file=sys.stderr)
        pd = phase_diagram(tick)
        print('\nbuckled chain (recorded, analysed from MCAP)', file=sys.stderr)
        bc = buckled_chain(out_dir, tick)
        print('waves, both signs of ko', file=sys.stderr)
        wv = waves(tick)
        results = {'revision': rev, 'truss': truss, 'phase_diagram': pd, 'buckled_chain': bc, 'waves': wv,
                   'runs': runs[0], 'wall_s': time.monotonic() - t0}
        cache.write_text(json.dumps(results))
    figs = _plots(results, out_dir)
    md = write_markdown(results, out_dir)
    print(f'wrote {md} and {len(figs)} figures')
    for s in results['truss']:
        print(f'truss B = {s["hinge_stiffness"] * 1e3:g} mN m/rad: ko_c/B = {s["ko_c_over_b"]:.4f} '
              f'(paper {CEP_KO_C_OVER_B:.4f}, {_rel(s["ko_c_over_b"], CEP_KO_C_OVER_B)}), '
              f'exponent {s["exponent"]:.3f} (paper 0.5)')
    print('not built yet: ' + '; '.join(NOT_BUILT))
    return 0
