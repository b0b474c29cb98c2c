"""Analysis of a recording, as the paper analyses its lab videos (pure: numpy, matplotlib; no ROS).

Input is what :func:`core.mcap_io.read_recording` returns. Two sources of vertex positions:

* ``state``: the bridge's ground truth (``/chain/state``: positions, angles, torques per tick);
* ``markers``: positions recovered by the tracker from camera images (``/chain/markers``); hinge
  angles are then computed from the positions (theta = pi + the turning angle between bonds; a
  clamped end with a clamp anchor is measured against the clamp direction), torques are unknown.

``auto`` uses the ground truth when it is there, else the markers; the result says which it used.

Observables (paper Methods Sec. 2 and the captions of Figs. 2-4):

* snapping or not: the truss criterion (theta_S changes sign with a large swing) for truss runs;
  otherwise the sign changes of the first shape mode a_1;
* dominant frequency: FFT of the centre-of-mass displacement across the chain (Hann window);
* normalized Fourier modes a_k(t): the transverse displacement u_i of vertex i (across the rest
  chain direction) projected on sin(k pi s_i / L), s_i the rest arc length, divided by the norm of
  (a_1..a_K) at each instant, so that sum_k a_k^2 = 1 (the paper's Fig. 2c);
* theta_S = (dtheta_L + dtheta_R)/2 and theta_A = dtheta_L - dtheta_R of the two outer hinges (phase
  portrait); kymographs of dtheta and of the motor torques (vertex x time);
* locomotion: centre-of-mass velocity along the rest chain direction over the analysis window
  (``analysis.net_velocity``: averaged over one stroke, then least squares), in m/s and body lengths
  per second (body length = (N - 1) l0); the figure is along the axis the run's own locomotion is
  measured on (the rail, for the walker), with the same fit, so its title is the run's velocity.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from sim_bridge.encoder import counts_to_angle
from sim_bridge.physics.params import rest_direction
from sim_bridge.topic_names import EVENTS_TOPIC, MARKER_TOPIC, POSITION_SOURCES, STATE_TOPIC

from .analysis import (REST_SWING_COUNTS, TRANSIENT_FRACTION, Trajectory, changed_in_window, generic_observables,
                       locomotion_axis, net_velocity, truss_observables, turning_angles, value_in_force)
from .mcap_io import RecordingContents


class AnalysisError(ValueError):
    """A recording that cannot be analysed (no positions on the chosen source)."""


def trajectory(contents: RecordingContents, source: str = 'auto') -> Trajectory:
    """The recording's vertex trajectory from the ground-truth state or the tracked markers."""
    if source not in POSITION_SOURCES:
        raise AnalysisError(f'source = {source!r} is not allowed: one of {", ".join(POSITION_SOURCES)}')
    have_state = contents.count(STATE_TOPIC) > 0
    have_markers = contents.count(MARKER_TOPIC) > 0
    if source == 'auto':
        source = 'state' if have_state else 'markers' if have_markers else ''
    if source == '' or (source == 'state' and not have_state) or (source == 'markers' and not have_markers):
        what = {'': f'neither {STATE_TOPIC} nor {MARKER_TOPIC}', 'state': STATE_TOPIC, 'markers': MARKER_TOPIC}
        raise AnalysisError(f'{contents.path}: no messages on {what[source]}; nothing to analyse')
    params = contents.run_metadata().get('parameters', {})
    theta0 = float(params.get('theta0', math.pi))
    direction = np.asarray(rest_direction(params.get('chain_direction', (1.0, 0.0)),
                                          float(params.get('tilt', 0.0))))
    if source == 'state':
        msgs = [m for _r, m in contents.decoded(STATE_TOPIC)]
        t = np.array([m.sim_time for m in msgs])
        pos = np.stack([np.column_stack([m.x, m.y]) for m in msgs])
        angles = np.array([list(m.angles) for m in msgs])
        hinged = _hinged(params, angles)
        dtheta = np.where(hinged[None, :], angles - theta0, 0.0)
        torques = np.array([list(m.torques) for m in msgs])
        return Trajectory(t, pos, dtheta, torques, direction, source='ground truth (/chain/state)')
    msgs = [m for _r, m in contents.decoded(MARKER_TOPIC)]
    t = _marker_times(contents, np.array([m.stamp.sec + m.stamp.nanosec * 1e-9 for m in msgs]), have_state)
    n = max(len(m.ids) for m in msgs)
    pos = np.full((len(msgs), n, 2), np.nan)
    for k, m in enumerate(msgs):
        for j, i in enumerate(m.ids):
            if m.valid[j]:
                pos[k, i] = (m.x[j], m.y[j])
    t, pos, filled = _with_missing_frames(t, pos)
    pos = _fill_invalid(pos)
    ext, n_left = _with_anchors(pos, params, direction)
    dtheta = (turning_angles(ext) + (math.pi - theta0))[:, n_left:n_left + n]
    dtheta = np.where(_hinged(params, None, n)[None, :], dtheta, 0.0)
    return Trajectory(t, pos, dtheta, np.zeros((len(t), n)), direction,
                      source='tracked markers (/chain/markers)', filled_frames=filled)


def _with_missing_frames(t: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The frames on their uniform grid: where frames are missing (the tracker dropped them to keep up,
    or the recording lost them), a gap of k frame periods (the median one) gets k - 1 frames of
    unknown positions (NaN) at evenly spaced times, which :func:`_fill_invalid` then interpolates as
    markers not found. The FFT and the analysis window assume uniform samples: without the missing
    frames, a truss filmed at 50 fps with 40 of its 400 frames dropped (10 of them in the window) read
    1.803 Hz for 1.665 Hz (tests/test_mcap_io.py). Returns (t, pos, how many were added)."""
    if len(t) < 3:
        return t, pos, 0
    period = float(np.median(np.diff(t)))
    if not period > 0:
        return t, pos, 0
    missing = np.maximum(np.rint(np.diff(t) / period).astype(int) - 1, 0)
    if not missing.any():
        return t, pos, 0
    at = np.arange(len(t)) + np.concatenate([[0], np.cumsum(missing)])     # each frame's place on the grid
    grid = np.arange(at[-1] + 1)
    out = np.full((len(grid),) + pos.shape[1:], np.nan)
    out[at] = pos
    return np.interp(grid, at, t), out, int(missing.sum())


def _marker_times(contents: RecordingContents, stamps: np.ndarray, have_state: bool) -> np.ndarray:
    """The run's time [s] of each tracked frame. A frame is stamped with the state it shows (the camera
    node): sim time in lockstep, wall time in realtime; the recorded states map either to the run's
    time, so the frames line up with the schedule, also in a recording that joined late. Without states
    (a lab video, ``track --record``) the frames' own times from the first one."""
    if have_state:
        states = [m for _r, m in contents.decoded(STATE_TOPIC)]
        stamp = np.array([m.stamp.sec + m.stamp.nanosec * 1e-9 for m in states])
        order = np.argsort(stamp)
        return np.interp(stamps, stamp[order], np.array([m.sim_time for m in states])[order])
    return stamps - stamps[0]


def _hinged(params: dict, angles: Optional[np.ndarray], n: Optional[int] = None) -> np.ndarray:
    """Which vertices have a hinge: from the run's parameters (the engine's own topology), else all
    vertices whose recorded angle ever differs from pi (an end without a hinge reads exactly pi)."""
    n = angles.shape[1] if angles is not None else int(n)
    try:
        import dataclasses

        from sim_bridge.physics import ChainEngine, ChainParams
        names = {f.name for f in dataclasses.fields(ChainParams)}
        p = ChainParams(**{k: (tuple(v) if isinstance(v, list) and k.endswith('direction') or k == 'origin'
                               else v) for k, v in params.items() if k in names})
        h = np.asarray(ChainEngine(p).has_hinge, bool)
        if len(h) == n:
            return h
    except Exception:                      # noqa: BLE001 (no or foreign metadata: fall back)
        pass
    if angles is None:
        h = np.ones(n, bool)
        h[[0, -1]] = False
        return h
    return np.any(angles != math.pi, axis=0)


def _with_anchors(pos: np.ndarray, params: dict, direction: np.ndarray) -> tuple[np.ndarray, int]:
    """Positions with the clamp anchors added where the run had them (so end hinges can be measured),
    and how many were added before vertex 0."""
    if not params.get('clamp_anchor', False):
        return pos, 0
    l0 = float(params.get('arm_length', np.linalg.norm(pos[0, 1] - pos[0, 0])))
    parts = [pos]
    n_left = 0
    if params.get('left_end') == 'clamped':
        parts.insert(0, np.repeat((pos[0, 0] - l0 * direction)[None, None, :], len(pos), axis=0))
        n_left = 1
    if params.get('right_end') == 'clamped':
        parts.append(np.repeat((pos[0, -1] + l0 * direction)[None, None, :], len(pos), axis=0))
    return np.concatenate(parts, axis=1), n_left


def _fill_invalid(pos: np.ndarray) -> np.ndarray:
    """Linear interpolation in time over frames where a marker was not found (reported as such)."""
    out = pos.copy()
    t = np.arange(len(pos))
    for i in range(pos.shape[1]):
        for c in range(2):
            v = out[:, i, c]
            ok = np.isfinite(v)
            if ok.any() and not ok.all():
                out[:, i, c] = np.interp(t, t[ok], v[ok])
    return out


def shape_modes(tr: Trajectory, n_modes: int = 4) -> np.ndarray:
    """(T, K) normalized Fourier modes a_k of the transverse vertex displacements (sum a_k^2 = 1)."""
    n = tr.positions.shape[1]
    normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
    s = (tr.positions[0] - tr.positions[0, 0]) @ tr.chain_direction
    length = s[-1] - s[0] if n > 1 and s[-1] != s[0] else 1.0
    ends = tr.positions[:, [0, -1]] @ normal
    # Transverse displacement relative to the line through the two end vertices.
    frac = (s - s[0]) / length
    u = tr.positions @ normal - (ends[:, :1] * (1 - frac) + ends[:, 1:] * frac)
    k = np.arange(1, n_modes + 1)
    basis = np.sin(np.pi * np.outer(frac, k))                # (N, K)
    a = u @ basis
    norm = np.linalg.norm(a, axis=1, keepdims=True)
    return np.divide(a, norm, out=np.zeros_like(a), where=norm > 0)


#: Analyses whose observables a recording gets from the same code as the run (local_run.scenario_observables).
SCENARIO_ANALYSES = ('generic', 'wave', 'locomotion', 'kick_recovery', 'digger', 'response_time')
#: What a trajectory without torques (tracked markers) cannot tell.
TORQUE_FIGURES = ('max_abs_torque_nm', 'saturated_fraction', 'response_time_s', 'response_observer',
                  'response_resolution_s', 'response_within_paper_bound', 'paper_response_bound_s')


def recorded_events(contents: RecordingContents) -> list[dict[str, Any]]:
    """The changes made to the run from outside (``/chain/events``: kicks, live sets), as schedule
    entries ``{t, kick|set: {...}}`` in the order the bridge applied them."""
    if EVENTS_TOPIC not in contents.topics:
        return []
    return [{'t': float(m.t), m.kind: json.loads(m.args_json)} for _raw, m in contents.decoded(EVENTS_TOPIC)]


def _schedule_with(meta: dict[str, Any], events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The recorded run's schedule with the changes made live (``events``), in time order (a scheduled
    event at the same time first, as the bridge applied them)."""
    return sorted(list(meta.get('schedule') or []) + list(events), key=lambda e: float(e['t']))


def scenario_of_recording(contents: RecordingContents):
    """The scenario a recording's run ran, to run it again: the recorded parameters (every one, the
    digger's bed included), the schedule with the changes made live (``/chain/events``) in the order
    the bridge applied them, the run's name and description, and where it came from. A lockstep or
    local run of it repeats the recorded run (README: a live set and kick in lockstep equal the local
    run with both scheduled). AnalysisError when the file holds no run metadata (a tracked video
    without ``--scenario``) or its parameters do not make a scenario."""
    from .scenario import ParameterError, build
    meta = contents.run_metadata()
    if not meta.get('parameters'):
        raise AnalysisError(f'{contents.path} holds no run metadata (parameters): there is no run to write out')
    schedule = _schedule_with(meta, recorded_events(contents))
    rev = str(meta.get('git_revision', ''))[:12]
    origin = (f'Rebuilt from the recording {contents.path.name} ({meta.get("transport", "?")}, '
              f'{meta.get("clock", "?")}{", revision " + rev if rev else ""}); the changes made live are '
              'in its schedule. ')
    try:
        return build(str(meta.get('scenario') or 'recording'), origin + str(meta.get('description', '')).strip(),
                     dict(meta['parameters']), schedule, str(contents.path))
    except (ParameterError, TypeError, ValueError) as exc:
        raise AnalysisError(f'the recording\'s parameters do not make a scenario ({exc})') from None


def engine_of(meta: dict[str, Any], events: Sequence[dict[str, Any]] = ()):
    """(scenario, engine) of a recorded run: the scenario rebuilt from the recorded parameters and
    schedule (with ``events``, the changes made live, in time order), and a fresh engine of it for
    the set-up (hinges, fixed vertices, ground line); without the digger's bed, which is not
    recorded. AnalysisError where the parameters do not make a scenario."""
    from sim_bridge.physics import ChainEngine

    from .scenario import ParameterError, build
    params = dict(meta.get('parameters', {}))
    params['bed_beads'] = 0                       # the set-up only: no bed to settle
    try:
        schedule = _schedule_with(meta, events)
        scn = build(meta.get('scenario') or 'recording', '', params, schedule)
    except (ParameterError, TypeError, ValueError) as exc:
        raise AnalysisError(f'the recording\'s parameters do not make a scenario ({exc}); '
                            'its scenario observables cannot be computed') from None
    return scn, ChainEngine(scn.chain)


def _scenario_observables(meta: dict[str, Any], tr: Trajectory, events: list[dict[str, Any]]) -> dict[str, Any]:
    """The observables the run itself reported (walking velocity, wave direction, recovery, ...), from the
    recorded trajectory and the run's engine (:func:`engine_of`). Not from a recording: the
    digger's final bed (the beads are not recorded), so no hole width."""
    from .local_run import kick_vertex, scenario_observables
    scn, eng = engine_of(meta, events)
    return scenario_observables(scn, tr, eng, kick_vertex(scn, eng))


def analyze(contents: RecordingContents, source: str = 'auto', n_modes: int = 4) -> dict[str, Any]:
    tr = trajectory(contents, source)
    meta = contents.run_metadata()
    params = meta.get('parameters', {})
    w = tr.window()
    n = tr.positions.shape[1]
    l0 = float(params.get('arm_length', np.linalg.norm(tr.positions[0, 1] - tr.positions[0, 0]) if n > 1 else 0))
    body = (n - 1) * l0
    com = tr.positions.mean(axis=1)
    count = counts_to_angle(1, int(params['encoder_counts'])) if params.get('encoder_counts') else None
    generic = generic_observables(tr, encoder_count_rad=count)     # a run's figures, its rest rule included
    f = generic['dominant_frequency_hz']
    modes = shape_modes(tr, max(1, min(n_modes, n - 2)))     # no more modes than interior vertices
    a1 = modes[w, 0]
    a1_changes = int(np.sum(np.diff(np.sign(a1[np.abs(a1) > 0.2])) != 0))
    tw = tr.t[w]
    v = net_velocity(tw, com[w] @ tr.chain_direction)[0]
    hinged = [i for i in range(n) if np.any(tr.dtheta[:, i] != 0)]
    out: dict[str, Any] = {
        'recording': str(contents.path), 'complete': contents.complete, 'source': tr.source,
        'scenario': meta.get('scenario', ''), 'frames': int(len(tr.t) - tr.filled_frames),
        'duration_s': float(tr.t[-1] - tr.t[0]) if len(tr.t) else 0.0,
        'analysis_window_s': [float(tw[0]), float(tw[-1])] if len(tw) else [0.0, 0.0],
        **generic,
        'frequency_source': (f'none: the chain is at rest (no hinge swings by more than {REST_SWING_COUNTS:g} encoder counts)'
                             if generic.get('at_rest') else
                             'FFT of the centre-of-mass displacement across the chain (Hann window)'),
        'at_rest': bool(generic.get('at_rest')),
        'mode_a1_sign_changes': a1_changes,
        'mode_rms': [float(np.sqrt(np.mean(modes[w, k] ** 2))) for k in range(modes.shape[1])],
        'a1_a2_correlation': (float(np.corrcoef(modes[w, 0], modes[w, 1])[0, 1])
                              if len(tw) > 2 and np.std(modes[w, 0]) > 0 and np.std(modes[w, 1]) > 0 else 0.0),
        'velocity_along_chain_m_s': v,
        'velocity_along_chain_bl_s': v / body if body > 0 else 0.0,
        'body_length_m': body,
    }
    events = recorded_events(contents)
    if params.get('analysis') == 'truss':      # labelled with the ko and B in force at the end, as a run's
        schedule = list(meta.get('schedule') or []) + events
        series = {k: value_in_force(float(params.get(k, 0.0)), sorted(
            ((float(e['t']), float(e['set'][k])) for e in schedule if k in (e.get('set') or {})), key=lambda c: c[0]),
            tr.t) for k in ('ko', 'digital_stiffness')}
        b = float(np.mean(params.get('hinge_stiffness', 1.0))) + float(series['digital_stiffness'][-1])
        gamma = float(np.mean(params.get('hinge_damping', 0.0)))
        out.update(truss_observables(tr, b, gamma, float(series['ko'][-1])))
        changed = changed_in_window(tr, series)
        if changed:
            out['changed_in_analysis_window'] = changed
    else:
        out['snapping'] = bool(a1_changes >= 2)
        out['snap_frequency_hz'] = f if out['snapping'] else 0.0
    if len(hinged) >= 2:
        left, right = tr.dtheta[:, hinged[0]], tr.dtheta[:, hinged[-1]]
        out['theta_s_peak_to_peak_rad'] = float(np.ptp(0.5 * (left + right)[w]))
        out['theta_a_peak_to_peak_rad'] = float(np.ptp((left - right)[w]))
    if events:
        out['live_events'] = events
    if params.get('analysis') in SCENARIO_ANALYSES:
        out.update(_scenario_observables(meta, tr, events))
    if tr.source.startswith('tracked markers'):    # no torques in images: say nothing of them
        for k in TORQUE_FIGURES:
            out.pop(k, None)
        out['torques'] = 'unknown: the markers carry none'
        out['frames_filled'] = tr.filled_frames     # missing frames, interpolated (_with_missing_frames)
    out['_trajectory'] = tr
    # The locomotion figure: the centre of mass along the axis the run's own locomotion is measured on
    # (the rail, for the walker), and over the analysis window its average over one stroke and the
    # fit of that average, whose slope is the run's velocity (net_velocity, as the run computes it).
    name, axis = locomotion_axis(params.get('slide_end', ''), params.get('slide_direction', (1.0, 0.0)),
                                 tr.chain_direction)
    along = (com - com[0]) @ axis
    out['_locomotion_axis'] = (name, axis)
    out['_locomotion_along_m'] = along
    out['_locomotion_m_s'], out['_locomotion_avg_t'], out['_locomotion_avg_m'] = net_velocity(tw, along[w])
    out['_modes'] = modes
    out['_hinged'] = hinged
    return out


def write_plots(result: dict[str, Any], out_dir: Path) -> list[Path]:
    """PNG figures of an :func:`analyze` result; returns the paths written."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tr: Trajectory = result['_trajectory']
    modes = result['_modes']
    hinged = result['_hinged']
    written = []
    src = tr.source

    def save(fig, name):
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    normal = np.array([-tr.chain_direction[1], tr.chain_direction[0]])
    com = tr.positions.mean(axis=1)
    w = tr.window()
    dt = float(np.median(np.diff(tr.t))) if len(tr.t) > 1 else 1.0
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.plot(tr.t, (com @ normal) * 1e3)
    a.set_xlabel('time t [s]')
    a.set_ylabel('centre of mass across chain [mm]')
    a.set_title(f'centre of mass ({src})', fontsize=9)
    x = com[w] @ normal
    x = x - x.mean()
    if len(x) > 8:
        spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
        freq = np.fft.rfftfreq(len(x), dt)
        b.semilogy(freq[1:], spec[1:] + 1e-30)
        b.axvline(result['dominant_frequency_hz'], color='r', ls='--',
                  label=f'dominant {result["dominant_frequency_hz"]:.3g} Hz')
        b.legend(fontsize=8)
    b.set_xlabel('frequency f [Hz]')
    b.set_ylabel('|FFT| [a.u.]')
    b.set_title('spectrum of the centre-of-mass motion (analysis window)', fontsize=9)
    save(fig, 'com_spectrum.png')

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for k in range(modes.shape[1]):
        ax.plot(tr.t, modes[:, k], color=None if k < 2 else '0.6', lw=1.2 if k < 2 else 0.8, label=f'a_{k + 1}')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('normalized mode amplitude a_k [1]')
    ax.set_title('Fourier modes of the transverse vertex displacements', fontsize=9)
    ax.legend(fontsize=8, ncol=4)
    save(fig, 'modes.png')

    if len(hinged) >= 2:
        left, right = tr.dtheta[:, hinged[0]], tr.dtheta[:, hinged[-1]]
        fig, ax = plt.subplots(figsize=(4.6, 4.2))
        ax.plot(left - right, 0.5 * (left + right), lw=0.8)
        ax.set_xlabel('theta_A = dtheta_L - dtheta_R [rad]')
        ax.set_ylabel('theta_S = (dtheta_L + dtheta_R)/2 [rad]')
        ax.set_title(f'phase portrait, hinges {hinged[0]} and {hinged[-1]}', fontsize=9)
        save(fig, 'phase_portrait.png')

    for name, data, label in (('kymograph_angles.png', tr.dtheta, 'angle deviation dtheta [rad]'),
                              ('kymograph_torques.png', tr.torques * 1e3, 'motor torque [mN m]')):
        if not np.any(data):
            continue
        fig, ax = plt.subplots(figsize=(8, 3.6))
        lim = float(np.max(np.abs(data))) or 1.0
        im = ax.imshow(data.T, aspect='auto', origin='lower', cmap='RdBu_r', vmin=-lim, vmax=lim,
                       extent=(tr.t[0], tr.t[-1], -0.5, data.shape[1] - 0.5), interpolation='nearest')
        ax.set_xlabel('time t [s]')
        ax.set_ylabel('vertex index i')
        fig.colorbar(im, ax=ax, label=label)
        ax.set_title('kymograph: ' + label.split(' [')[0], fontsize=9)
        save(fig, name)

    fig, ax = plt.subplots(figsize=(8, 3.6))
    name, v = result['_locomotion_axis'][0], result['_locomotion_m_s']
    ta, xa = result['_locomotion_avg_t'], result['_locomotion_avg_m']
    ax.plot(tr.t, result['_locomotion_along_m'] * 1e3, lw=0.9, label='centre of mass')
    if len(ta) > 2:
        ax.plot(ta, xa * 1e3, lw=1.6, label='averaged over one stroke (analysis window)')
        ax.plot(ta, (xa.mean() + v * (ta - ta.mean())) * 1e3, 'k--', lw=1, label='linear fit of the average')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel(f'centre of mass along {name} [mm]')
    body = result.get('body_length_m') or 0.0
    per_body = f', {v / body:.3g} BL/s' if body > 0 else ''
    ax.set_title(f'locomotion along {name}: {v * 1e3:.3g} mm/s{per_body}', fontsize=9)
    ax.legend(fontsize=7, loc='best')
    save(fig, 'locomotion.png')
    return written


def public(result: dict[str, Any]) -> dict[str, Any]:
    """The JSON-able part of an :func:`analyze` result."""
    return {k: v for k, v in result.items() if not k.startswith('_')}


__all__ = ['AnalysisError', 'TRANSIENT_FRACTION', 'analyze', 'public', 'scenario_of_recording',
           'shape_modes', 'trajectory', 'write_plots']
