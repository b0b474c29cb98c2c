"""``oddchain``: the command line of the emulation (one console entry point).

Subcommands: run, analyze, info, replay, track, render, sweep, bench, report, stability, scenario, clean-shm, and topic,
node, param, kick, record, viz, vertex (to talk to a running emulation: ``live``). Each has ``--help``. Errors in the
input (a scenario field, a value out of range) give one line naming the field, the value and the
allowed range, and exit code 1; a command-line usage error exits 2 (argparse).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from typing import Any

from sim_bridge.controller import ControllerError
from sim_bridge.physics import ParameterError

from .core.verdicts import PAPER_KO_C_OVER_B, papers_threshold_applies, verdict
from .dds_profile import MULTIHOST_HEARTBEAT_S
from .launcher import Interrupted, signal_exit_code, signal_name


def _on_sigterm(_sig, _frame):
    raise Interrupted('SIGTERM')


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def _print_human(summary: dict) -> None:
    skip = {'pids', 'launcher_events', 'trajectory_npz', 'recording'}
    for k, v in summary.items():
        if k in skip:
            continue
        if isinstance(v, dict):
            v = ', '.join(f'{a}={_fmt(b)}' for a, b in v.items())
        print(f'  {k:28s} {_fmt(v)}')


_bar_open = [False]          # a progress bar is on the terminal's last line, without its newline


def _progress(done: int, total: int) -> None:
    if sys.stderr.isatty():
        width = 30
        filled = int(width * done / max(total, 1))
        sys.stderr.write(f'\r  [{"#" * filled}{"." * (width - filled)}] {done}/{total} ticks')
        _bar_open[0] = done != total
        if done == total:
            sys.stderr.write('\n')
        sys.stderr.flush()


def _say(line: str) -> None:
    """The launcher's lines (a signal, a failed node), each on its own line below the bar."""
    _end_progress_line()
    print(line, file=sys.stderr, flush=True)


def _end_progress_line() -> None:
    """After a run stopped before its last tick: end the bar's line, so that what follows starts on its own."""
    if _bar_open[0]:
        sys.stderr.write('\n')
        sys.stderr.flush()
        _bar_open[0] = False


def cmd_run(args: argparse.Namespace) -> int:
    from .core.scenario import load, parse_set
    overrides = parse_set(args.set or [])
    if args.duration is not None:
        overrides['duration'] = str(args.duration)
    scn = load(args.scenario, overrides)
    record = record_path(args.record) if args.record else None
    plots = plots_dir(args.plots) if args.plots else None
    scratch = None
    if plots and not record:              # the figures come from a recording, as analyze's: a temporary one
        import tempfile
        from pathlib import Path
        scratch = Path(tempfile.mkdtemp(prefix='oddchain-plots-'))
        record = scratch / 'run.mcap'
    try:
        return _run_and_report(args, scn, overrides, record, plots, asked_record=scratch is None)
    finally:
        if scratch is not None:
            import shutil
            shutil.rmtree(scratch, ignore_errors=True)


def _run_and_report(args: argparse.Namespace, scn, overrides: dict, record, plots, asked_record: bool) -> int:
    from .core.local_run import run_local
    external = _int_list(args.external_vertices, '--external-vertices') if args.external_vertices else []
    if args.transport == 'local':
        if external:
            raise ParameterError(f'--external-vertices = {args.external_vertices!r} is not allowed with --transport '
                                 'local: a local run has no processes to leave out (use --transport dds)')
        if args.work_dir:
            raise ParameterError(f'--work-dir = {args.work_dir!r} is not allowed with --transport local: '
                                 'a local run starts no processes and writes no run files')
        if args.stall_timeout is not None:
            raise ParameterError(f'--stall-timeout = {args.stall_timeout!r} is not allowed with --transport local: '
                                 'a local run has no processes to watch')
        if args.clock == 'realtime':
            raise ParameterError("--clock = 'realtime' is not allowed with --transport local: "
                                 'the local transport has no wall clock (use lockstep)')
        res = run_local(scn, progress=None if args.json else _progress)
        _end_progress_line()
        summary = res.summary
        summary['processes'] = 1
        if record:
            from .dds_run import run_metadata
            from .local_record import record_local
            meta = run_metadata(scn, overrides, 'lockstep')
            summary['recording'] = record_local(record, scn, res, meta)
    else:
        import os

        from .dds_run import check_external, run_dds
        if not args.external_wait > 0:
            raise ParameterError(f'--external-wait = {args.external_wait!r} is not allowed: > 0 [s]')
        from sim_bridge.progress import STALL_TIMEOUT_S
        stall = STALL_TIMEOUT_S if args.stall_timeout is None else args.stall_timeout
        if not stall >= 0:
            raise ParameterError(f'--stall-timeout = {stall!r} is not allowed: >= 0 [s] (0: no limit)')
        external = check_external(scn, external)
        domain = os.environ.get('ROS_DOMAIN_ID', '0')
        if sys.stderr.isatty() and not args.json:        # how to reach it while it runs (README, CLI)
            print(f'  over DDS on ROS_DOMAIN_ID={domain}; from another terminal: '
                  './oddchain topic list, ./oddchain param set /chain/bridge ko VALUE, ./oddchain kick VERTEX --dy M',
                  file=sys.stderr)
        if external:                                    # said always: the run waits for someone to start them
            names = ', '.join(f'/chain/v{i:02d}' for i in external)
            print(f'  tick 0 waits (at most {args.external_wait:g} s) for the external vertices {names} on '
                  f'ROS_DOMAIN_ID={domain}: start each from another terminal with ./oddchain vertex INDEX '
                  f'({", ".join(str(i) for i in external)}), or run your own node on its topics (README, External vertices)',
                  file=sys.stderr, flush=True)
        summary = run_dds(scn, overrides, clock=args.clock,
                          say=(lambda s: None) if args.json else _say, record=record,
                          record_options={'compression': args.compression, 'chunk_seconds': args.chunk_seconds},
                          keep_files=False, work_dir=args.work_dir, return_interrupted=True,
                          external=external, external_wait=args.external_wait,
                          progress=None if args.json else _progress, stall_timeout=stall)
        _end_progress_line()
        summary.pop('pids', None)
    if plots:
        summary['plots'] = _plots_of(record, plots)
        if not asked_record:
            summary.pop('recording', None)
    if record and asked_record and not args.json:
        r = summary.get('recording', {})
        lost = r.get('lost', 0) + r.get('missing_vs_ticks', 0)
        print(f'recorded {r.get("messages", 0)} messages on {len(r.get("topics", {}))} topics to {record} '
              f'({r.get("bytes", 0) / 1e6:.2f} MB of messages, {r.get("compression", "")}); lost {lost}',
              file=sys.stderr)
        if r.get('problem'):
            print(f'  warning: {r["problem"]}', file=sys.stderr)
    if papers_threshold_applies(scn):
        summary['paper_ko_c_over_b'] = PAPER_KO_C_OVER_B
    if args.json:
        print(json.dumps(summary, indent=1, default=float))
    else:
        print(f'{scn.name}: {scn.description.strip().splitlines()[0] if scn.description else ""}')
        _print_human({k: v for k, v in summary.items() if k != 'plots'})
        line = verdict(scn, summary)                  # what it found, beside the paper
        if line:
            print(f'  -> {line}')
        for p in summary.get('plots') or []:
            print(f'  plot: {p}')
    if summary.get('interrupted'):
        return signal_exit_code(summary['interrupted'])
    return 1 if summary.get('error') else 0


def _int_list(text: str, field_name: str) -> list[int]:
    try:
        return [int(x) for x in text.replace(',', ' ').split()]
    except ValueError:
        raise ParameterError(f'{field_name} = {text!r} is not allowed: vertex indices, e.g. 2 or 1,3') from None


def record_path(value: str, field_name: str = '--record'):
    """The absolute path of a recording to write (``run --record``, ``record OUT``), or a ParameterError."""
    from pathlib import Path
    p = Path(value)
    if p.suffix != '.mcap':
        raise ParameterError(f'{field_name} = {value!r} is not allowed: the path must end in .mcap')
    if p.is_dir():
        raise ParameterError(f'{field_name} = {value!r} is not allowed: it is a directory')
    return p.resolve()


def plots_dir(value: str):
    """The folder for ``run --plots`` (made when the figures are written), or a ParameterError."""
    from pathlib import Path
    p = Path(value)
    if p.exists() and not p.is_dir():
        raise ParameterError(f'--plots = {value!r} is not allowed: it is a file, not a folder')
    return p


def _plots_of(record, out_dir) -> list[str]:
    """``run --plots``: the figures ``analyze --plots`` draws, from the run's recording; a recording
    that cannot be analysed (a run stopped before its first state) gives none, and says why."""
    from .core.mcap_io import RecordingError, read_recording
    from .core.recording_analysis import AnalysisError, analyze, write_plots
    try:
        return [str(p) for p in write_plots(analyze(read_recording(record)), out_dir)]
    except (RecordingError, AnalysisError, OSError) as exc:
        print(f'oddchain run: no plots: {exc}', file=sys.stderr)
        return []


def cmd_analyze(args: argparse.Namespace) -> int:
    from .core.mcap_io import RecordingError, read_recording
    from .core.recording_analysis import AnalysisError, analyze, public, write_plots
    try:
        contents = read_recording(args.recording)
        if not contents.complete:
            print(f'oddchain analyze: warning: {contents.recovered_line()}', file=sys.stderr)
        result = analyze(contents, source=args.source)
    except (RecordingError, AnalysisError) as exc:
        print(f'oddchain analyze: {exc}', file=sys.stderr)
        return 1
    if args.plots:
        result['plots'] = [str(p) for p in write_plots(result, args.plots)]
    out = public(result)
    if args.json:
        print(json.dumps(out, indent=1, default=float))
    else:
        print(f'{args.recording}: {out["frames"]} frames, {out["duration_s"]:.2f} s, source: {out["source"]}')
        _print_human({k: v for k, v in out.items() if k not in ('recording', 'source', 'plots')})
        line = _recording_verdict(contents, out)
        if line:
            print(f'  -> {line}')
        for p in out.get('plots', []):
            print(f'  plot: {p}')
    return 0


def _recording_verdict(contents, result: dict):
    """The run's verdict line (core.verdicts) for an analysed recording, from the scenario it
    recorded; None for a recording without a run's metadata (a tracked video)."""
    from .core.recording_analysis import AnalysisError, scenario_of_recording
    try:
        scn = scenario_of_recording(contents)
    except AnalysisError:
        return None
    return verdict(scn, result)


def cmd_info(args: argparse.Namespace) -> int:
    import datetime as _dt

    from .core.mcap_io import RecordingError, read_recording
    from .core.recording_analysis import recorded_events
    try:
        contents = read_recording(args.recording)
    except RecordingError as exc:
        print(f'oddchain info: {exc}', file=sys.stderr)
        return 1
    d = contents.describe()
    d['live_events'] = recorded_events(contents)
    if args.json:
        print(json.dumps(d, indent=1))
        return 0

    def when(s):
        return _dt.datetime.fromtimestamp(s, _dt.timezone.utc).strftime('%Y-%m-%d %H:%M:%S.%f')[:-3] + ' UTC'
    state = 'complete' if d['complete'] else f'truncated: {d["problem"]}'
    print(f'File:      {d["path"]} ({d["bytes"] / 1e6:.2f} MB, {state})')
    if d['start_unix_s'] > 1e9:      # wall-clock log times (a run over DDS); else the run's or the video's clock
        print(f'Duration:  {d["duration_s"]:.3f} s, {when(d["start_unix_s"])} to {when(d["end_unix_s"])}')
    else:
        print(f'Duration:  {d["duration_s"]:.3f} s, log times {d["start_unix_s"]:.3f} to {d["end_unix_s"]:.3f} s')
    sim = d.get('simulated')
    if sim:
        pace = (f', {sim["realtime_factor"]:.2f}x realtime' if sim.get('realtime_factor') else '')
        print(f'Simulated: {sim["first_s"]:.3f} to {sim["last_s"]:.3f} s of the run\'s clock, ticks {sim["first_tick"]} to '
              f'{sim["last_tick"]} ({sim["states"]} states{pace})')
    print(f'Messages:  {d["messages"]}')
    run = d['run']
    if run:
        print(f'Run:       {run.get("scenario", "?")} ({run.get("transport", "?")}, {run.get("clock", "?")}), seed '
              f'{run.get("seed", "?")}, git {run.get("git_revision", "?")}')
        if run.get('command'):
            print(f'Command:   {run["command"]}')
    j = d['joined_run']
    if j:                            # written by `oddchain record`, which joined the run as it went on
        print(f'Recorder:  joined the run going on (oddchain record): ticks {j.get("first_tick", "?")} to '
              f'{j.get("last_tick", "?")}, every topic from tick {j.get("all_topics_from_tick", "?")}; '
              f'stopped: {j.get("stopped_because", "?")}')
        if j.get('problem'):
            print(f'           warning: {j["problem"]}')
    width = max((len(r['topic']) for r in d['topics']), default=5)
    print('Topics:')
    for r in d['topics']:
        lost = '' if r['lost'] is None else f'  lost {r["lost"]}'
        rate = f'{r["rate_hz"]:8.2f} Hz' if r['messages'] > 1 else '       - Hz'
        print(f'  {r["topic"]:{width}s}  {r["type"]:34s} {r["messages"]:7d} msgs  {rate}{lost}')
    for title, rows in (('Schedule', d['schedule']), ('Live events', d['live_events'])):
        if rows:
            print(f'{title}:')
            for e in rows:
                kind = next(k for k in e if k != 't')
                print(f'  t = {float(e["t"]):8.2f} s  {kind} {json.dumps(e[kind])}')
    if contents.run_metadata().get('parameters'):
        print(f'Run again: ./oddchain scenario {args.recording} --yaml > again.yaml; ./oddchain run again.yaml')
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from .core.mcap_io import RecordingError
    from .replay import replay
    try:
        out = replay(args.recording, rate=args.rate, loop=args.loop, topics=args.topics, start=args.start,
                     clock=args.clock, wait=args.wait)
    except (RecordingError, ValueError) as exc:
        print(f'oddchain replay: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f'replayed {out["messages_sent"]} messages ({out["recording_span_s"]:.2f} s of recording) '
              f'in {out["wall_time_s"]:.2f} s')
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench
    return bench.main(args)


def build_parser() -> argparse.ArgumentParser:
    from sim_bridge.topic_names import POSITION_SOURCES
    from .core.scenario import list_scenarios
    ap = argparse.ArgumentParser(prog='oddchain', description='ROS 2 distributed emulation of the odd active '
                                 'filament of "Nonreciprocal buckling makes active filaments polyfunctional".')
    sub = ap.add_subparsers(dest='command', metavar='COMMAND', required=True)

    run = sub.add_parser('run', help='run a scenario (local in-process, or distributed over DDS)',
                         description='Run a scenario. Shipped scenarios: ' + ', '.join(list_scenarios())
                         + '; or give the path of your own YAML file (oddchain scenario NAME shows every '
                         'parameter of one, --yaml writes it as a file to start from).')
    run.add_argument('scenario', help='scenario name or YAML path')
    run.add_argument('--transport', choices=('dds', 'local'), default='dds',
                     help='dds: bridge + one process per vertex (default); local: in-process, no DDS')
    run.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep',
                     help='lockstep: deterministic, as fast as DDS allows; realtime: wall clock (DDS only)')
    run.add_argument('--set', action='append', metavar='KEY=VALUE',
                     help='override a scenario parameter, SI units (repeatable), e.g. --set ko=6e-3; a motor gain '
                          'may be given in bits (--set ko=0.01bit, 846 mN m/rad per bit) and an angle in degrees '
                          '(--set tilt=5deg); '
                          '--set controller=FILE.py:NAME runs your own control law in every vertex '
                          '(README, Controllers), --set controller_args.NAME=VALUE one of its arguments')
    run.add_argument('--duration', type=float, help='simulated time [s] (same as --set duration=...)')
    run.add_argument('--json', action='store_true', help='print one JSON object with the results')
    run.add_argument('--record', metavar='PATH.mcap',
                     help='record every topic to this MCAP file (ros2msg schemas, CDR messages)')
    run.add_argument('--plots', metavar='DIR',
                     help='write the figures analyze --plots draws (centre of mass and its spectrum, modes, phase '
                     'portrait, angle and torque kymographs, locomotion) into DIR, from the run\'s recording: '
                     'the --record file, or a temporary one removed after')
    run.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                     help='chunk compression of the recording (default zstd)')
    run.add_argument('--chunk-seconds', type=float, default=1.0,
                     help='close a chunk every this many seconds: at most this much is lost on SIGKILL (default 1)')
    run.add_argument('--external-vertices', metavar='LIST',
                     help='dds: do not start these vertices (e.g. 2 or 1,3): someone else runs them on this '
                     'ROS_DOMAIN_ID (./oddchain vertex INDEX, a node of your own, hardware); tick 0 waits for them')
    from .dds_run import DEFAULT_EXTERNAL_WAIT
    run.add_argument('--external-wait', type=float, default=DEFAULT_EXTERNAL_WAIT, metavar='S',
                     help=f'with --external-vertices: how long tick 0 waits for them [s] (default {DEFAULT_EXTERNAL_WAIT:g})')
    run.add_argument('--work-dir', metavar='DIR',
                     help='dds: keep the run\'s files here (the bridge\'s result, its trajectory .npz, every '
                     'node\'s log). Without it they go to a temp dir that a successful run removes '
                     '(a failed run keeps it and prints log_dir)')
    from sim_bridge.progress import STALL_TIMEOUT_S
    run.add_argument('--stall-timeout', type=float, metavar='S',
                     help='dds: a run whose tick stands still this long beyond its tick_timeout, or whose bridge '
                     'has not ended as long after its last tick, is stuck: every node writes its stacks to its '
                     f'log and the run is stopped with an error (default {STALL_TIMEOUT_S:g} s; 0: wait for ever)')
    run.set_defaults(func=cmd_run)

    an = sub.add_parser('analyze', help='analyse a recording (MCAP) like a lab recording',
                        description='Analyse an MCAP recording: snapping, dominant frequency (FFT of the '
                        'centre of mass), Fourier modes a_k, theta_S/theta_A, kymographs, locomotion velocity. '
                        'A truncated file is analysed up to where it breaks, with a warning.')
    an.add_argument('recording', help='path of the .mcap file')
    an.add_argument('--json', action='store_true', help='print one JSON object with the figures')
    an.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    an.add_argument('--source', choices=POSITION_SOURCES, default='auto',
                    help='ground-truth state or tracked markers (auto: state if recorded)')
    an.set_defaults(func=cmd_analyze)

    inf = sub.add_parser('info', help='what a recording (MCAP) holds: topics, counts, rates, the run, its events',
                         description='What a recording holds, as ros2 bag info says it: file size and whether it '
                         'is complete, its time span, messages per topic with type, rate and the recorder\'s loss '
                         'count, the run (scenario, transport, clock, seed, git revision, command), its schedule '
                         'and the changes made to it live (/chain/events).')
    inf.add_argument('recording', help='path of the .mcap file')
    inf.add_argument('--json', action='store_true', help='print one JSON object')
    inf.set_defaults(func=cmd_info)

    rp = sub.add_parser('replay', help='republish a recording over DDS with its original timing',
                        description='Replay an MCAP recording over DDS (serialized bytes, original timing '
                        'or scaled); with --clock it also publishes /clock from the recording\'s time.')
    rp.add_argument('recording', help='path of the .mcap file')
    rp.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1 = recorded timing)')
    rp.add_argument('--loop', action='store_true', help='start again at the end, until Ctrl-C')
    rp.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics (default: all)')
    rp.add_argument('--start', type=float, default=0.0, help='skip the first START seconds of the recording')
    rp.add_argument('--clock', action='store_true', help='publish /clock (100 Hz) with the recording\'s time')
    rp.add_argument('--wait', type=float, default=1.0, help='wait at most this many seconds for a matched subscriber on every replayed topic before starting (default 1)')
    rp.add_argument('--json', action='store_true', help='print one JSON object with what was sent')
    rp.set_defaults(func=cmd_replay)

    tk = sub.add_parser('track', help='track markers in a video file (OpenCV), no ROS needed',
                        description='Track N markers in a video (mp4/avi via OpenCV VideoCapture): subpixel '
                        'centroids, ids stable across frames, per-frame validity; JSON out, and with '
                        '--record an MCAP recording for `oddchain analyze` (a lab video analysed as an '
                        'emulated run is).')
    tk.add_argument('video', help='video file, or an image sequence as a printf pattern (frame_%%04d.png)')
    tk.add_argument('--fps', type=float, help='the camera\'s frame rate, where the file\'s is missing or wrong '
                    '(an image sequence: OpenCV assumes 25)')
    tk.add_argument('--markers', type=int, required=True, metavar='N', help='number of markers (vertices)')
    tk.add_argument('--json', metavar='OUT', help='write the JSON here (default: print it)')
    tk.add_argument('--metres-per-pixel', type=float, default=1e-3, help='scale [m/px] (default 1e-3)')
    tk.add_argument('--calibration', metavar='FILE', help='calibration JSON published by the camera node')
    tk.add_argument('--marker-radius-px', type=float, help='marker radius [px] (default: 5 mm at the scale)')
    tk.add_argument('--record', metavar='OUT.mcap', help='also write the tracks as a recording that `oddchain '
                    'analyze` reads like an emulated run\'s (/chain/markers, one message per frame)')
    tk.add_argument('--scenario', metavar='NAME', help='with --record: the set-up the video shows, a shipped '
                    'scenario or a YAML file (its parameters and schedule; --set on top); it must have as '
                    'many vertices as --markers')
    tk.add_argument('--set', action='append', metavar='KEY=VALUE', help='with --record: a scenario parameter '
                    'of the set-up the video shows (chain_direction, left_end, analysis, ...; SI units); '
                    'n_vertices is the markers, arm_length the median tracked bond length unless set')
    tk.set_defaults(func=lambda a: __import__('oddchain_nodes.track_video', fromlist=['main_args']).main_args(a))

    sw = sub.add_parser('sweep', help='sweep one scenario parameter (resumable, progress bar, CSV/JSON table)',
                        description='Run a scenario once per value of one parameter. Completed points are kept '
                        'in OUT/points.jsonl, so an interrupted sweep resumes where it stopped.')
    sw.add_argument('scenario', help='scenario name or YAML path')
    sw.add_argument('--param', required=True, help='the parameter to sweep (any --set key), e.g. ko')
    sw.add_argument('--values', metavar='LIST', help='comma-separated values (SI units; or each with a unit, '
                    '0.01bit)')
    sw.add_argument('--range', nargs=3, type=float, metavar=('A', 'B', 'STEP'), help='A to B (included) by STEP')
    sw.add_argument('--unit', choices=('bit', 'deg'), help='the --values / --range numbers are in this unit: bit '
                    '(a motor gain, ko or digital_stiffness: 846 mN m/rad per bit, as the paper gives its truss '
                    'sweep) or deg (an angle: tilt, theta0); the table is in SI units')
    sw.add_argument('--jobs', type=int, default=1, help='points run in parallel (local transport only)')
    sw.add_argument('--transport', choices=('local', 'dds'), default='local', help='how each point runs (default local)')
    sw.add_argument('--set', action='append', metavar='KEY=VALUE', help='fixed overrides for every point')
    sw.add_argument('--duration', type=float, help='simulated time per point [s]')
    sw.add_argument('--out', metavar='DIR', help='output folder (default sweeps/SCENARIO-PARAM)')
    sw.add_argument('--json', action='store_true', help='print the table as JSON')
    sw.add_argument('--protocol', action='store_true',
                    help='the paper\'s protocol: one continuous run up from 0 and one down from 0, each value held '
                    '--duration s (default 30), analysed per hold (ko, strain, tau_max, digital_stiffness)')
    sw.set_defaults(func=lambda a: __import__('oddchain_nodes.sweep', fromlist=['main_args']).main_args(a))

    bench = sub.add_parser('bench', help='benchmarks that print ratios side by side',
                           description='Benchmarks. physics: engine vs scipy solve_ivp (Radau); '
                           'dds: lockstep ticks/s of the distributed emulation (naive executor, ours, ours + '
                           'SCHED_FIFO), realtime latency at N = 22, the largest N holding each target, and the '
                           'per-message DDS profile (~5 min); tracker: our tracker vs cv2.HoughCircles; '
                           'recorder: the MCAP recorder under the N = 22 load and multiples of it; response: the 2-unit '
                           'impulse test over DDS in realtime, repeated, against the paper\'s 50 ms bound; discovery: '
                           'how long a process joining a running run takes to see all of it, at Fast DDS\'s '
                           'announcement period and at 0.25 s, and a run\'s launch to tick 0 with more first '
                           'announcements and with Fast DDS\'s; link: a lockstep truss, its writers\' heartbeat at '
                           f'Fast DDS\'s 3 s and at {MULTIHOST_HEARTBEAT_S:g} s (what a run over several hosts uses), '
                           'on one host and split over two network namespaces (UDPv4) joined by a plain link and '
                           'by one shaped to drop packets (needs root).')
    bench.add_argument('which', choices=('physics', 'dds', 'tracker', 'recorder', 'response', 'discovery', 'link'))
    bench.add_argument('--json', action='store_true', help='print one JSON object with the figures')
    bench.add_argument('--quick', action='store_true', help='shorter runs (for smoke tests; dds: no largest-N search)')
    bench.set_defaults(func=cmd_bench)

    rp = sub.add_parser('report', help='rerun the paper\'s experiments and write a Markdown report with figures',
                        description='Runs the truss (onset, frequencies, exponent, collapse, phase diagram), the '
                        'buckled chain (analysed from its MCAP recording), the one-way waves, the crawler (speed, '
                        'gait vs ko), the walker (velocity vs tilt, its regimes vs ko and rail friction, which '
                        'sign of ko walks, the stability of its lean), kick recovery, the follower-force truss and the digger (hole width '
                        'for both signs of ko), and '
                        'writes OUT_DIR/report.md with PNG figures, each number beside the paper\'s (~2-6 min on '
                        '2 cores). Each finished experiment is kept in OUT_DIR/partial.json: started again at the '
                        'same clean git revision, an interrupted report goes on from there.')
    rp.add_argument('out_dir', metavar='OUT_DIR', help='folder for report.md, the figures and results.json')
    rp.add_argument('--reuse', action='store_true', help='reuse OUT_DIR/results.json instead of rerunning')
    rp.add_argument('--jobs', type=int, default=None, metavar='J',
                    help='worker processes for the runs (default: one per core); the results do not depend on it')
    rp.set_defaults(func=lambda a: __import__('oddchain_nodes.report', fromlist=['main_args']).main_args(a))

    st = sub.add_parser('stability', help='linear stability of the rest state of a standing chain on a rail',
                        description='Run the scenario locally for --settle s at --from-ko, find the equilibrium '
                        'near its final shape in the rigid-arm model (sim_bridge/physics/standing.py) and print '
                        'its leading eigenvalue; with --ko-range, follow it in ko and print where it turns '
                        'unstable. Scheduled events are not applied. Needs a clamped end on a sideways rail '
                        'along x and a free foot on the ground (the walker).')
    st.add_argument('scenario', help='scenario name or YAML path (e.g. walker)')
    st.add_argument('--set', action='append', metavar='KEY=VALUE', help='override a scenario parameter, SI units')
    from .core.units import arg_type
    st.add_argument('--from-ko', type=arg_type('ko'), metavar='KO',
                    help='ko [N m/rad, or in bits: 0.01bit] of the settling run (default: the scenario\'s)')
    st.add_argument('--settle', type=float, metavar='S', help='simulated time of the settling run [s] (default 60)')
    st.add_argument('--ko-range', nargs=3, type=arg_type('ko'), metavar=('A', 'B', 'STEP'),
                    help='follow the equilibrium over ko = A to B by STEP [N m/rad, or each in bits]')
    st.add_argument('--plot', metavar='PNG', help='with --ko-range: draw the leading eigenvalue vs ko here')
    st.add_argument('--json', action='store_true', help='print one JSON object with the results')
    st.set_defaults(func=lambda a: __import__('oddchain_nodes.stability', fromlist=['main_args']).main_args(a))

    sc = sub.add_parser('scenario', help='list the scenarios, or show every parameter of one (or write it as a file '
                        'to edit)',
                        description='Without SCENARIO: the shipped scenarios, each with the figure of the paper it '
                        'reproduces. With one: every parameter of the run it makes (defaults included, --set '
                        'applied; * marks a value that is not the default) with its meaning and unit, and its '
                        'schedule; --yaml prints it as a complete scenario file that run, sweep and report take. '
                        'Given a recording (.mcap), the run it holds: its parameters and schedule with the changes '
                        'made live, to run it again.')
    sc.add_argument('scenario', nargs='?', help='scenario name, YAML path, or a recording (PATH.mcap)')
    sc.add_argument('--set', action='append', metavar='KEY=VALUE', help='override a scenario parameter, SI units')
    sc.add_argument('--yaml', action='store_true', help='print a complete scenario file (YAML), for a copy to edit')
    sc.add_argument('--json', action='store_true', help='print one JSON object')
    sc.set_defaults(func=cmd_scenario)

    cl = sub.add_parser('clean-shm', help='remove the Fast DDS shared-memory files that no process uses',
                        description='Remove the Fast DDS ports and segments in /dev/shm that processes killed with '
                        'SIGKILL left behind: those that no running process has mapped and whose locks no '
                        'process holds (a new listener on a stale port would reuse its old capacity); also '
                        'our Fast DDS profile files in the temp dir whose process no longer runs.')
    cl.add_argument('--dry-run', action='store_true', help='only count what would be removed')
    cl.add_argument('--json', action='store_true', help='print one JSON object with the counts')
    cl.set_defaults(func=cmd_clean_shm)

    from .render_video import add_parser as add_render
    add_render(sub)
    from .live import add_parsers
    add_parsers(sub)
    return ap


def cmd_scenario(args: argparse.Namespace) -> int:
    import dataclasses

    from sim_bridge.physics.params import ChainParams

    from .core.scenario import RUN_FIELDS, field_docs, list_scenarios, load, parse_set, to_file, to_yaml
    if not args.scenario:
        if args.set or args.yaml:
            raise ParameterError('--set and --yaml are not allowed without a SCENARIO: name one (oddchain scenario)')
        rows = [(name, load(name)) for name in list_scenarios()]
        if args.json:
            print(json.dumps([{'name': n, 'paper': s.paper, 'file': s.source} for n, s in rows], indent=1))
        else:
            for n, s in rows:
                print(f'  {n:16s} {s.paper}')
            print('oddchain scenario NAME: every parameter of one; --yaml: as a file to copy and edit')
        return 0
    if args.scenario.endswith('.mcap'):             # the run a recording holds, to run it again
        from .core.mcap_io import RecordingError, read_recording
        from .core.recording_analysis import AnalysisError, scenario_of_recording
        if args.set:
            raise ParameterError('--set is not allowed with a recording: write it out with --yaml and edit that')
        try:
            scn = scenario_of_recording(read_recording(args.scenario))
        except (RecordingError, AnalysisError) as exc:
            print(f'oddchain scenario: {exc}', file=sys.stderr)
            return 1
    else:
        scn = load(args.scenario, parse_set(args.set or []))
    doc = to_file(scn)
    if args.yaml:
        print(to_yaml(scn, f'{scn.name}: every parameter in SI units (oddchain scenario {args.scenario} --yaml)'),
              end='')
        return 0
    if args.json:
        print(json.dumps(dict(doc, file=scn.source), indent=1))
        return 0
    defaults = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                for f in dataclasses.fields(ChainParams)}
    defaults.update({k: d for k, (_, d, _) in RUN_FIELDS.items()})
    docs = field_docs()
    import textwrap
    print(f'{scn.name}: {scn.paper}' if scn.paper else scn.name)
    print(f'  file: {scn.source}')
    if scn.description.strip():
        print(textwrap.fill(' '.join(scn.description.split()), width=100, initial_indent='  ',
                            subsequent_indent='  '))
    print('  parameters (SI units; * not the default):')
    for k, v in doc['parameters'].items():
        d = defaults.get(k)
        changed = '*' if (list(v) if isinstance(v, tuple) else v) != (list(d) if isinstance(d, tuple) else d) else ' '
        print(f'   {changed} {k:24s} {_fmt(v):14s} {docs.get(k, "")}')
    for e in doc.get('schedule', []):
        print(f'  schedule: {json.dumps(e)}')
    return 0


def cmd_clean_shm(args: argparse.Namespace) -> int:
    from .dds_profile import SHM_DIR, remove_stale_profiles, remove_stale_shm
    r = remove_stale_shm(dry_run=args.dry_run)
    r['profiles'] = remove_stale_profiles(dry_run=args.dry_run)
    if args.json:
        print(json.dumps(r))
    else:
        verb = 'would remove' if args.dry_run else 'removed'
        print(f'{verb} {r["files"]} files in {SHM_DIR} ({r["ports"]} ports, {r["segments"]} segments, '
              f'{r["bytes"] / 1e6:.1f} MB) that no process uses, and {r["profiles"]} profile files of '
              'processes that are gone')
    return 0


def _engine_errors() -> tuple:
    """The engine's errors said in one line (SingularDynamics), where the engine was imported at all (a
    command that never ran the physics cannot have raised them; importing it costs ~0.3 s)."""
    engine = sys.modules.get('sim_bridge.physics.engine')
    return (engine.SingularDynamics,) if engine is not None else ()


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    old_term = signal.signal(signal.SIGTERM, _on_sigterm)    # SIGTERM stops a command as Ctrl-C does
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        name = signal_name(exc)
        print(f'\noddchain {args.command}: interrupted ({name})', file=sys.stderr)
        return signal_exit_code(name)
    except BrokenPipeError:          # `oddchain info X | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())    # no second error at exit
        return 128 + signal.SIGPIPE
    except Exception as exc:         # last: a re-raise here skips the clauses above
        if not isinstance(exc, (ParameterError, ControllerError) + _engine_errors()):
            raise
        _end_progress_line()
        print(f'oddchain {args.command}: {exc}', file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, old_term)


def console_main() -> int:
    """The ``oddchain`` command (setup.py's entry point): :func:`main`, then the quick exit of our
    processes (``launcher.end_process``). The interpreter's last garbage collection took 0.17-0.21 s
    of every command (numba's dispatchers, the modules); 0.03-0.05 s is left of it for a local run,
    ~0.12 s for a command that joined a run (2026-12-24)."""
    from .launcher import end_process
    rc = main()
    end_process()
    return rc


if __name__ == '__main__':
    sys.exit(console_main())
