"""A scenario on the distributed emulation: the bridge plus one process per vertex, over DDS.

Builds the node specs from the scenario, launches them with :class:`Launcher`, and reads back the
bridge's result (JSON summary + npz trajectory). Used by ``oddchain run --transport dds``, the
tests and the benchmarks.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from sim_bridge.controller import check as check_controller, source_text
from sim_bridge.progress import STALL_TIMEOUT_S, StallWatch, read_progress

from .core.scenario import Scenario
from .dds_profile import remove_stale_ports
from .launcher import Interrupted, LaunchError, Launcher, NodeSpec

PY = sys.executable

#: The files a run writes into its work dir: the bridge's result (and its trajectory, RESULT_FILE + '.npz'),
#: the recorder's and the tracker's stats, the bridge's tick as it goes (sim_bridge/progress.py: the
#: terminal's bar and the stall watch). A ``work_dir`` given again is cleared of them first.
RESULT_FILE, RECORDING_STATS, TRACKER_STATS, PROGRESS_FILE = 'result.json', 'recording.json', 'tracker.json', 'progress'
RUN_FILES = (RESULT_FILE, RESULT_FILE + '.npz', RECORDING_STATS, TRACKER_STATS, PROGRESS_FILE)
#: The launcher's exit code for a run stopped because it was stuck (``stall_timeout``).
STALLED_EXIT_CODE = 5
#: The run's :func:`run_metadata` (what a recording says about its run), written before the nodes start.
RUN_METADATA = 'run_metadata.json'
#: The scenario's controller and its arguments, for the vertex processes.
CONTROLLER_FILE = 'controller.json'
#: [s] how long the bridge (tick 0) and the vertices (their links) wait for external vertices.
DEFAULT_EXTERNAL_WAIT = 300.0


#: [MB] what one process of a run takes of the machine's memory (its PSS: the shared libraries counted
#: once over the processes that map them). Measured (2026-12-25, /proc/PID/smaps_rollup): a vertex 35 MB
#: in a 12-vertex run and 38 MB in a 40-vertex one, as each participant keeps what it has discovered of
#: the others (~0.1 MB per other process); the bridge ~140 MB, the command itself ~120 MB.
VERTEX_PROCESS_MB, PER_PEER_MB, BRIDGE_AND_COMMAND_MB = 40.0, 0.1, 300.0


def memory_needed_mb(n_processes: int) -> float:
    """[MB] the estimated memory of a run of ``n_processes`` processes (bridge and vertices)."""
    return BRIDGE_AND_COMMAND_MB + n_processes * (VERTEX_PROCESS_MB + PER_PEER_MB * n_processes)


def available_memory_mb() -> Optional[float]:
    """[MB] MemAvailable of /proc/meminfo (what can be had without swapping); None where unknown."""
    try:
        with open('/proc/meminfo') as f:
            kb = next(int(line.split()[1]) for line in f if line.startswith('MemAvailable:'))
    except (OSError, StopIteration, ValueError, IndexError):
        return None
    return kb / 1024.0


def check_memory(scn: Scenario, n_processes: int, available_mb: Optional[float] = None) -> None:
    """Refuse (ParameterError, naming n_vertices) a run whose processes would not fit in this machine's
    available memory (:func:`memory_needed_mb`), before any starts: a 500-vertex chain over DDS would
    start 500 interpreters and run the machine out of memory. The local transport has no such limit."""
    from sim_bridge.physics import ParameterError
    avail = available_memory_mb() if available_mb is None else available_mb
    need = memory_needed_mb(n_processes)
    if avail is None or need <= avail:
        return
    extra = n_processes - scn.chain.n_vertices           # the bridge and the run's other processes
    most = scn.chain.n_vertices
    while most > 0 and memory_needed_mb(most + extra) > avail:
        most -= 1
    raise ParameterError(
        f'n_vertices = {scn.chain.n_vertices} is not allowed over DDS on this machine: its {n_processes} processes '
        f'need ~{need / 1024:.1f} GB of memory (~{VERTEX_PROCESS_MB:g} MB each and {PER_PEER_MB:g} MB more per other '
        f'process) and {avail / 1024:.1f} GB are available: at most ~{most} vertices here. '
        '--transport local runs a chain of any length in one process')


def check_external(scn: Scenario, external: Sequence[int]) -> list[int]:
    """The vertices to leave out of the launch (``run --external-vertices``): each must exist and have a
    hinge (a free end has no motor and gets no reading: nothing to run outside); else a ParameterError."""
    from sim_bridge.physics import ParameterError
    n = scn.chain.n_vertices
    hinged, _ = _vertex_roles(scn)
    out = sorted(set(int(i) for i in external))
    for i in out:
        if not 0 <= i < n:
            raise ParameterError(f'--external-vertices: vertex {i} is not allowed: the chain has vertices 0 to {n - 1}')
        if i not in hinged:
            raise ParameterError(f'--external-vertices: vertex {i} is not allowed: it has no hinge (a free end: no '
                                 f'reading, no motor); vertices with a hinge: {hinged}')
    return out


def vertex_specs(scn: Scenario, clock: str, respawn: Optional[bool] = None,
                 netns: Optional[dict[int, str]] = None, spin: str = 'waitset', recorders: int = 0,
                 work: Optional[Path] = None, join_timeout: Optional[float] = None) -> list[NodeSpec]:
    """One vertex process per vertex. A scenario's ``controller`` reaches them in ``work``/controller.json
    (its ``controller_args`` are a mapping, which a --ros-args value cannot carry). ``join_timeout``:
    how long each waits for its links (``VertexNode.join``; default its own 10 s)."""
    hinged_idx, _ = _vertex_roles(scn)
    controller_file = ''
    if scn.run['controller']:
        if work is None:
            raise ValueError('vertex_specs: a scenario with a controller needs the run\'s work dir')
        controller_file = str(Path(work) / CONTROLLER_FILE)
        Path(controller_file).write_text(json.dumps({'controller': scn.run['controller'],
                                                     'controller_args': scn.run['controller_args']}))
    p = scn.chain
    hinged = [i in hinged_idx for i in range(p.n_vertices)]
    specs = []
    for i in range(p.n_vertices):
        nbs = [j for j in (i - 1, i + 1) if 0 <= j < p.n_vertices and hinged[j]] or [-2]
        enabled = hinged[i] and i not in scn.run['disabled_vertices']
        args = {'index': i, 'n_vertices': p.n_vertices, 'ko': float(p.ko), 'tau_max': float(p.tau_max),
                'digital_stiffness': float(p.digital_stiffness), 'enabled': enabled, 'has_hinge': hinged[i],
                'control_rate': 1.0 / p.control_period, 'theta0': float(p.theta0), 'clock': clock,
                'spin': spin, 'recorders': recorders}
        if join_timeout is not None:
            args['join_timeout'] = float(join_timeout)
        if controller_file:
            args['controller_file'] = controller_file
        cmd = [PY, '-m', 'oddchain_nodes.vertex_node', '--ros-args', '-r', f'__node:=v{i:02d}',
               '-r', '__ns:=/chain']
        for k, v in args.items():
            cmd += ['-p', f'{k}:={_ros_value(v)}']
        cmd += ['-p', 'neighbors:=[' + ','.join(str(j) for j in nbs) + ']']
        if netns and i in netns:              # another "host": a network namespace of this machine
            cmd = ['ip', 'netns', 'exec', netns[i]] + cmd
        specs.append(NodeSpec(f'/chain/v{i:02d}', cmd,
                              respawn=scn.run['respawn'] if respawn is None else respawn,
                              required=not scn.run['keep_going']))
    return specs


def use_sender_segments(bridge: NodeSpec, vertices: list[NodeSpec], scn: Scenario) -> None:
    """The ``bridge`` and the ``vertices`` get SHM segments that hold the recorder's health-check
    window of their samples (``dds_profile.segment_for``), so that a recorder held up for seconds
    loses nothing they sent meanwhile; unless ``$ODDCHAIN_SHM_SEGMENT_BYTES`` is set (the user's size
    for every node, 0 for Fast DDS's default). Every run, recorded or not: a recorder can join it
    (``oddchain record``; with Fast DDS's 512 KiB the truss's bridge holds only ~70 ticks, less than a
    lockstep run's RECORDER_LAG_TICKS). The memory is the machine's /dev/shm: 4 MiB for the truss's
    bridge, 1.5 MiB a vertex, ~47 MiB in all at N = 22 (the wave). The vertices send 2 samples a tick (angle,
    torque), the bridge its per-tick topics (state, clock, the encoders)."""
    from .dds_profile import SEGMENT_ENV, segment_for
    if SEGMENT_ENV in os.environ:
        return
    period = scn.chain.control_period
    bridge.env[SEGMENT_ENV] = str(segment_for(len(bridge_tick_topics(scn)), period))
    for spec in vertices:
        spec.env[SEGMENT_ENV] = str(segment_for(2, period))


def bridge_spec(scn: Scenario, overrides: dict[str, Any], clock: str, result_path: Path,
                wait_for_recorder: bool = False, wait_for_camera: bool = False, state_listeners: int = 0,
                spin: str = 'waitset', run_info: Optional[Path] = None,
                start_timeout: Optional[float] = None, progress_file: Optional[Path] = None) -> NodeSpec:
    # --set values travel in a file: a JSON string is not a valid --ros-args parameter value.
    ov = result_path.with_name('overrides.json')
    ov.write_text(json.dumps(overrides))
    cmd = [PY, '-m', 'sim_bridge.bridge_node', '--ros-args', '-p', f'scenario:={scn.source or scn.name}',
           '-p', f'overrides_file:={ov}', '-p', f'clock:={clock}',
           '-p', f'result_path:={result_path}', '-p', f'wait_for_recorder:={_ros_value(wait_for_recorder)}',
           '-p', f'wait_for_camera:={_ros_value(wait_for_camera)}', '-p', f'state_listeners:={int(state_listeners)}',
           '-p', f'spin:={spin}']
    if run_info is not None:
        cmd += ['-p', f'run_info_file:={run_info}']
    if start_timeout is not None:
        cmd += ['-p', f'start_timeout:={float(start_timeout)!r}']
    if progress_file is not None:
        cmd += ['-p', f'progress_file:={progress_file}']
    return NodeSpec('/chain/bridge', cmd, main=True)


def bridge_tick_topics(scn: Scenario) -> list[str]:
    """The bridge's own topics with one message per control tick: the state, the clock, the encoders."""
    from sim_bridge.topics import STATE_TOPIC, encoder_topic
    hinged, _ = _vertex_roles(scn)
    return [STATE_TOPIC, '/clock'] + [encoder_topic(i) for i in hinged]


def per_tick_topics(scn: Scenario, clock: str) -> list[str]:
    """The recorded topics with one message per control tick, checked against the bridge's tick count
    (in realtime the best-effort control loop's angles and torques may drop, so only the bridge's own)."""
    from sim_bridge.topics import angle_topic, torque_topic
    per_tick = bridge_tick_topics(scn)
    if clock == 'lockstep':
        hinged, enabled = _vertex_roles(scn)
        per_tick += [angle_topic(i) for i in hinged] + [torque_topic(i) for i in enabled]
    return per_tick


def recording_against_run(recording: dict[str, Any], run_ticks: int | None, per_tick: list[str]) -> dict[str, Any]:
    """The recorder's stats checked against the ticks the bridge says it ran. The recorder counts what
    is missing up to the last state it received, so a recorder that stopped receiving before the end
    (``dds_profile.RECORDER_HEALTH_CHECK_MS``) would count nothing: every per-tick topic is then
    counted against ``run_ticks`` in ``missing_by_topic`` / ``missing_vs_ticks``, and a ``problem``
    says where the file ends. Returns a new dict."""
    last = recording.get('bridge_ticks')
    if run_ticks is None or last is None or last >= run_ticks:
        return recording
    topics = recording.get('topics', {})
    by_topic = {t: run_ticks - topics[t]['messages'] for t in per_tick
                if t in topics and topics[t]['messages'] < run_ticks}
    return dict(recording, run_ticks=run_ticks, missing_by_topic=by_topic, missing_vs_ticks=sum(by_topic.values()),
                problem=f'the recording ends at tick {last} of the run\'s {run_ticks}: the recorder stopped '
                        'receiving before the run ended')


#: The order in which a run's nodes stop (``launcher.NodeSpec.stop_stage``): the bridge, vertices and
#: camera first, then the tracker (its queue of frames worked off meanwhile), the recorder last.
TRACKER_STOP_STAGE = 1
RECORDER_STOP_STAGE = 2


def recorder_spec(scn: Scenario, clock: str, path: Path, work: Path, meta: Path,
                  options: dict[str, Any] | None = None) -> NodeSpec:
    """The recorder node: every chain topic of the scenario (and the tracker's markers in a camera
    run) from the start, the rest discovered; ``meta`` is the run's :func:`run_metadata` file."""
    from sim_bridge.topics import (EVENTS_TOPIC, MARKER_TOPIC, RUN_RECORDER_NODE, STATE_TOPIC, angle_topic, encoder_topic,
                                   torque_topic)
    hinged, enabled = _vertex_roles(scn)
    topics = {STATE_TOPIC: 'oddchain_msgs/msg/ChainState', '/clock': 'rosgraph_msgs/msg/Clock',
              EVENTS_TOPIC: 'oddchain_msgs/msg/RunEvent'}
    for i in hinged:
        topics[encoder_topic(i)] = 'oddchain_msgs/msg/EncoderReading'
        topics[angle_topic(i)] = 'oddchain_msgs/msg/VertexAngle'
    for i in enabled:
        topics[torque_topic(i)] = 'oddchain_msgs/msg/TorqueCommand'
    if scn.run['camera']:
        # Given, not left to discovery: the recorder's ready (which tick 0 waits for) then covers it
        # by its matched count. Seen on the graph only (the bridge's look), a realtime camera run's
        # recording lacked the tracker's first 15 markers (0.3 s) in a run of 2026-12-25.
        topics[MARKER_TOPIC] = 'oddchain_msgs/msg/TrackedMarkers'
    per_tick = per_tick_topics(scn, clock)
    opts = dict(options or {})
    cmd = [PY, '-m', 'oddchain_nodes.recorder_node', '--ros-args', '-p', f'output:={path}',
           '-p', 'topics:=[' + ','.join(f'{t}={ty}' for t, ty in topics.items()) + ']',
           '-p', 'per_tick_topics:=[' + ','.join(per_tick) + ']',
           '-p', f'metadata_file:={meta}', '-p', f'stats_path:={work / RECORDING_STATS}',
           '-p', f'reliable:={"true" if clock == "lockstep" else "false"}']
    for k in ('compression', 'chunk_seconds'):
        if k in opts:
            cmd += ['-p', f'{k}:={opts[k]}']
    return NodeSpec(RUN_RECORDER_NODE, cmd, stop_stage=RECORDER_STOP_STAGE)


def camera_specs(scn: Scenario, work: Path, recorders: int = 0) -> list[NodeSpec]:
    """The camera (renders /chain/state) and the tracker (images -> /chain/markers; it holds its
    markers until its writer has matched the run's ``recorders``)."""
    from sim_bridge.physics import ChainEngine
    r = scn.run
    # The frame is centred on the chain at rest, so the camera can set up before the run starts.
    ox, oy = ChainEngine(scn.chain, backend='numpy').positions().mean(axis=0)
    cam = [PY, '-m', 'oddchain_nodes.camera_node', '--ros-args', '-p', f'fps:={float(r["camera_fps"])!r}',
           '-p', f'origin_x:={float(ox)!r}', '-p', f'origin_y:={float(oy)!r}',
           '-p', f'metres_per_pixel:={float(r["camera_metres_per_pixel"])!r}',
           '-p', f'noise:={float(r["camera_noise"])!r}', '-p', f'seed:={int(r["seed"])}']
    trk = [PY, '-m', 'oddchain_nodes.tracker_node', '--ros-args', '-p', f'n_markers:={scn.chain.n_vertices}',
           '-p', f'stats_path:={work / TRACKER_STATS}', '-p', f'recorders:={int(recorders)}']
    return [NodeSpec('/camera/camera', cam), NodeSpec('/camera/tracker', trk, stop_stage=TRACKER_STOP_STAGE)]


def run_metadata(scn: Scenario, overrides: dict[str, Any], clock: str, external: Sequence[int] = ()) -> dict[str, Any]:
    """What a recording says about its run: scenario, every parameter, git revision, seed, the
    source of a user's controller (``controller_source``) and the vertices run outside the launch
    (``external_vertices``)."""
    extra = {'controller_source': source_text(scn.run['controller'])} if scn.run['controller'] else {}
    if external:
        extra['external_vertices'] = sorted(int(i) for i in external)
    return {**extra, 'scenario': scn.name, 'scenario_source': scn.source or scn.name, 'description': scn.description,
            'parameters': scn.all_parameters(), 'overrides': overrides,
            'schedule': [{'t': e.t, e.kind: e.args} for e in scn.schedule], 'transport': 'dds', 'clock': clock,
            'seed': scn.run['seed'], 'git_revision': git_revision(), 'command': ' '.join(sys.argv),
            'started_unix_s': time.time()}


def git_revision() -> str:
    """``<sha>`` of the checkout this code runs from, ``+dirty`` when it has local changes."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(['git', '-C', str(root), 'rev-parse', 'HEAD'], capture_output=True, text=True,
                             timeout=5).stdout.strip()
        dirty = subprocess.run(['git', '-C', str(root), 'status', '--porcelain', '--untracked-files=no'],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return (sha + ('+dirty' if dirty else '')) if sha else 'unknown'


def _vertex_roles(scn: Scenario) -> tuple[list[int], list[int]]:
    """(vertices with a hinge, vertices whose motor is enabled)."""
    from sim_bridge.physics import ChainEngine
    from .core.local_run import running_motors
    has = ChainEngine(scn.chain).has_hinge
    return [i for i in range(scn.chain.n_vertices) if has[i]], running_motors(scn, has)


def _ros_value(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else '0.0'
    return str(v)


def run_dds(scn: Scenario, overrides: dict[str, Any], clock: str = 'lockstep', log_dir: Optional[Path] = None,
            extra_specs: list[NodeSpec] | None = None, on_ready: Callable[[Launcher], None] | None = None,
            on_start: Callable[[Launcher], None] | None = None,
            timeout: Optional[float] = None, say: Callable[[str], None] | None = None,
            record: Optional[Path] = None, record_options: dict[str, Any] | None = None,
            netns: Optional[dict[int, str]] = None, state_listeners: int = 0, spin: str = 'waitset',
            keep_files: bool = True, work_dir: Optional[Path] = None, return_interrupted: bool = False,
            external: Sequence[int] = (), external_wait: float = DEFAULT_EXTERNAL_WAIT,
            progress: Callable[[int, int], None] | None = None,
            stall_timeout: Optional[float] = STALL_TIMEOUT_S) -> dict:
    """Run a scenario over DDS; returns the bridge's summary plus ``processes`` and launcher facts.

    With ``record``, a recorder node writes every topic to that MCAP file (the bridge waits for it
    before tick 0) and the summary gains ``recording`` (counts and losses per topic).
    ``netns`` maps vertex indices to network namespaces (``ip netns``) to start them in: the chain
    split over several "hosts" of this machine; the caller sets up the namespaces and the DDS
    discovery between them (see tests/test_multihost.py).
    ``progress(tick, total)`` is called as the bridge's tick advances (a few times a second: the
    bridge writes it to ``progress`` in the work dir, ``sim_bridge/progress.py``) and once at the end.
    ``stall_timeout``: a run whose bridge's tick stands still that long (s) beyond the scenario's
    ``tick_timeout`` (a tick may wait that long for a vertex that does not answer), or whose bridge has
    not ended as long after its last tick, is stuck (:class:`sim_bridge.progress.StallWatch`): every node
    is asked for its stacks (into its log) and the run is stopped, with ``stalled`` and an ``error``
    that says where it stood (launcher exit code ``STALLED_EXIT_CODE``). None or 0: wait for ever, as
    ``timeout`` None does.
    ``spin``: how the bridge and the vertices wait for messages: ``waitset`` (their own wait set,
    :mod:`oddchain_nodes.take_loop`) or ``executor`` (a SingleThreadedExecutor: the naive design).
    The run's files (the bridge's result and trajectory ``trajectory_npz``, the nodes' logs unless
    ``log_dir`` is given) live in ``work_dir`` (created; kept) or else in a new ``oddchain-run-*``
    directory under the temp dir (``work_dir`` in the summary). ``keep_files=False`` and no
    ``work_dir``: a run that succeeded removes that directory before returning (the
    summary then has no ``trajectory_npz``, ``work_dir`` or ``log_dir`` inside it); a failed run
    always keeps it, so that its logs are not lost.
    ``external`` vertices are not started: someone else runs them (``oddchain vertex I``, a node of
    one's own, hardware) on this ROS_DOMAIN_ID; the bridge waits up to ``external_wait`` s for them
    before tick 0, and the launched vertices as long for their links (``VertexNode.join``).
    A launch stopped by SIGINT/SIGTERM (the launcher takes the signal and stops the nodes) raises
    :class:`~oddchain_nodes.launcher.Interrupted` once the run's files are kept, so that a caller doing
    many runs (a benchmark) stops too; with ``return_interrupted`` it returns the bridge's summary of
    the ticks it did (if any) instead, with ``interrupted`` (the signal's name) and an ``error`` that
    says how far it got.
    """
    p = scn.chain                      # refused before any process starts: a broken controller, and
    if scn.run['controller']:          # dynamics the bridge's engine could not solve at its first step
        check_controller(scn.run['controller'], scn.run['controller_args'], p.n_vertices, p.control_period)
    if not p.mass > 0:                 # only overdamped dynamics can be singular (no engine, no bed built else)
        from sim_bridge.physics import ChainEngine
        ChainEngine(p, backend='numpy').check_dynamics()    # the reference: no compiled kernels to load here
    # a process per vertex (but the external ones), the bridge, a recorder, a camera and its tracker
    check_memory(scn, 1 + p.n_vertices - len(set(external)) + (record is not None) + 2 * bool(scn.run['camera']))
    if work_dir is not None:
        work = Path(work_dir).resolve()
        work.mkdir(parents=True, exist_ok=True)
        keep_files = True
        for name in RUN_FILES:   # an earlier run's
            (work / name).unlink(missing_ok=True)
    else:
        work = Path(tempfile.mkdtemp(prefix='oddchain-run-'))
    log_dir = Path(log_dir) if log_dir else work / 'logs'
    result = work / RESULT_FILE
    meta = work / RUN_METADATA          # the bridge publishes it (/oddchain/run_info); the recorder keeps it
    external = check_external(scn, external)
    # what an external vertex needs to know besides: how many recorders its links must reach
    meta.write_text(json.dumps({**run_metadata(scn, overrides, clock, external), 'recorders': int(record is not None)},
                               default=str))
    wait = float(external_wait) if external else None
    progress_file = work / PROGRESS_FILE       # a work dir's earlier one was removed with RUN_FILES above
    bridge = bridge_spec(scn, overrides, clock, result, wait_for_recorder=record is not None,
                         wait_for_camera=bool(scn.run['camera']), state_listeners=state_listeners, spin=spin,
                         run_info=meta, start_timeout=wait, progress_file=progress_file)
    vertices = [v for i, v in enumerate(vertex_specs(scn, clock, netns=netns, spin=spin, recorders=int(record is not None),
                                                     work=work, join_timeout=wait)) if i not in external]
    specs = [bridge] + vertices + list(extra_specs or [])
    if scn.run['camera']:
        specs += camera_specs(scn, work, recorders=int(record is not None))
    if record is not None:
        specs.append(recorder_spec(scn, clock, Path(record).resolve(), work, meta, record_options))
    use_sender_segments(bridge, vertices, scn)
    if scn.run['rt_priority'] > 0:            # node_main.use_rt_priority: SCHED_FIFO in every node of the run
        for spec in specs:
            spec.env['ODDCHAIN_RT_PRIORITY'] = str(scn.run['rt_priority'])
    remove_stale_ports()                     # no process of the run on a port a killed one left
    launcher = Launcher(specs, log_dir, say=say)
    tick_wait = float(scn.run['tick_timeout'])
    shown, stalled = [None], ['']            # stalled: the watch's sentence, once the run is stuck
    watch = StallWatch(stall_timeout, grace=tick_wait)

    def show(got) -> None:                   # the bridge's tick, as the run goes (sim_bridge/progress.py)
        if progress and got is not None and got != shown[0]:
            shown[0] = got
            progress(*got)

    def stuck(why: str) -> str:
        return f'the run is stuck: {why} (stall_timeout {stall_timeout:g} s + tick_timeout {tick_wait:g} s)'

    def look(_launcher) -> None:
        got = read_progress(progress_file)
        show(got)
        why = watch.look(got)
        if why:
            stalled[0] = why
            asked = launcher.ask_everyone_for_stacks()
            raise LaunchError(stuck(why) + (f'; {len(asked)} nodes wrote their stacks to their logs' if asked else ''),
                              node=bridge.name, code=STALLED_EXIT_CODE)
    rc = launcher.run(on_ready=on_ready, timeout=timeout, on_start=on_start, on_poll=look)
    show(read_progress(progress_file))       # the last tick
    out: dict[str, Any] = {}
    if result.is_file():
        out = json.loads(result.read_text())
        out['trajectory_npz'] = str(result) + '.npz'
    rec_stats = work / RECORDING_STATS
    if record is not None:
        out['recording'] = (recording_against_run(json.loads(rec_stats.read_text()), out.get('ticks'),
                                                  per_tick_topics(scn, clock)) if rec_stats.is_file()
                            else {'path': str(record), 'error': 'the recorder wrote no stats (see its log)'})
    if scn.run['camera']:
        tf = work / TRACKER_STATS
        out['tracker'] = json.loads(tf.read_text()) if tf.is_file() else {'error': 'the tracker wrote no stats'}
    out['processes'] = len(specs)
    out['pids'] = launcher.pids()
    out['launcher_exit_code'] = rc
    out['launcher_events'] = launcher.events
    out['log_dir'] = str(log_dir)
    out['work_dir'] = str(work)
    if launcher.interrupted_by:     # stopped by the user (maybe as the run ended): what the bridge did is kept
        out['interrupted'] = launcher.interrupted_by
        if out.get('error'):
            out['error'] = f'{launcher.interrupted_by}: {out["error"]}'
        elif not result.is_file():
            bridge_log = log_dir / 'chain_bridge.log'
            ticked = bridge_log.is_file() and 'first tick done' in bridge_log.read_text(errors='replace')
            killed = [e for e in launcher.events if e.startswith(f'SIGKILL to {bridge.name}:')]
            out['error'] = (f'{launcher.interrupted_by}: the bridge wrote no result after its first tick '
                            f'({killed[0] + "; " if killed else ""}see {bridge_log})'
                            if ticked else f'{launcher.interrupted_by}: interrupted before the first tick')
    elif stalled[0]:
        out['stalled'] = stalled[0]
        out['error'] = (stuck(stalled[0]) + f'; stopped. Every node of ours still running wrote its threads\' stacks '
                        f'to its log: see {log_dir}')
        out['failed_node'] = launcher.failed_node
    elif rc != 0:
        last = launcher.last_log_line(launcher.failed_node)      # how the node that failed said why
        why = f'launch failed (exit {rc}); node: {launcher.failed_node}' + (f': {last}' if last else '')
        out['error'] = why + (f' (bridge: {out["error"]})' if out.get('error') else '')
        out['failed_node'] = launcher.failed_node
    if not keep_files and not out.get('error'):
        shutil.rmtree(work, ignore_errors=True)
        for key in ('trajectory_npz', 'work_dir') + (('log_dir',) if log_dir.is_relative_to(work) else ()):
            out.pop(key, None)
    if out.get('interrupted') and not return_interrupted:
        raise Interrupted(out['interrupted'])
    return out
