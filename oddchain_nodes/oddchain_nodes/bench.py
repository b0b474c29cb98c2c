"""``oddchain bench``: figures printed side by side in one run (ratios, not timed assertions).

physics  -- our engine (ROS4 Rosenbrock, exact analytic Jacobian, compiled kernels, zero-order hold per
            10 ms tick) against
            scipy.integrate.solve_ivp(method='Radau') on the same reduced ODE, restarted at every
            tick as the torque hold requires, with the same analytic Jacobian and tolerance; the max
            angle difference between the two trajectories says the accuracy is the same.
dds      -- the distributed emulation: lockstep ticks per wall second at N = 4, 12, 22 (and the
            ratio to real time, 100 Hz) for our vertices and bridge (own wait sets) beside the naive
            design (a SingleThreadedExecutor in every process), in the same run, with the
            physics-only (local) rate and the CPU per tick (bridge, per vertex); realtime latency
            median/p99, delivered torques and CPU share at N = 22, naive and ours; the largest N
            that holds each target; and the profile: the CPU cost of one DDS message between two
            processes (``pingpong``) against publish + take inside one process.
tracker  -- our marker tracker against a cv2.HoughCircles ROI tracker on the same rendered
            1920 x 1080 frames (12 and 22 markers): frames per second on one thread, accuracy.
recorder -- the MCAP recorder under the N = 22 realtime message load and multiples of it (a load
            generator process publishing over DDS), until the first lost message; and the MCAP
            writer alone on the same messages.
response -- the paper's 2-unit impulse test (scenario ``response-time``) over DDS in realtime, repeated:
            the response time of each run (one-tick resolution) against the hardware bound of 50 ms,
            with the run's message latency and bridge overruns, and the lockstep run beside it (0 by
            construction); before the runs, the machine alone (a 1 ms sleep loop for as long as the
            runs tick, normal and SCHED_FIFO): its own wake-up stalls beside the runs' latency maxima.
            A timing on a shared machine, so a benchmark and not a test: the tests check only that
            the neighbour reacts after the kick.
discovery -- how long a process that joins a running realtime truss (a recorder, ``topic list``, RViz2)
            takes to see every publisher of the run, with the run's processes announcing themselves at
            Fast DDS's default period (3 s, what runs use) and at 0.25 s (``ODDCHAIN_DDS_ANNOUNCEMENT_S``),
            side by side; and how long a lockstep walker's 7 processes take from their launch to tick 0
            with the first announcements runs use (``dds_profile.INITIAL_ANNOUNCEMENTS``) and with Fast
            DDS's, runs alternating.
link     -- a lockstep truss, its reliable writers' heartbeat at Fast DDS's 3 s and at the 0.1 s that a run
            over several hosts uses (``dds_profile.MULTIHOST_HEARTBEAT_S``), runs alternating: on one host
            (SHM: the cost there), and split over two network namespaces (vertices 2-3 on the other
            "host", over UDPv4) joined by a plain link (the cost) and by a link shaped to drop packets
            (what a lost sample costs: tick resends, timeouts, vertices declared absent). Needs root and
            iproute2.

``--json`` prints one JSON object with the same figures (field names in the README).
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from .core.scenario import load

BENCH_SCENARIO = 'buckled-chain'


def _chain(n: int, duration: float):
    return load(BENCH_SCENARIO, _overrides(n, duration))


def _overrides(n: int, duration: float) -> dict:
    # Anchored clamps, so that N = 4 still has free vertices (the truss geometry, Agilus hinges).
    return {'n_vertices': n, 'duration': duration, 'initial_kick': 1e-3, 'clamp_anchor': True}


def bench_physics(quick: bool) -> dict:
    from scipy.integrate import solve_ivp
    from sim_bridge.physics import ChainEngine
    from sim_bridge.torque_law import chain_torques
    rows = []
    t0 = time.perf_counter()     # load the compiled kernels (numba cache) before anything is timed
    backend = ChainEngine(_chain(4, 0.01).chain).backend
    load_s = time.perf_counter() - t0
    for n in (4, 12, 22, 64):
        ticks_ref = 20 if quick else 100
        ticks_ours = ticks_ref if quick else 300
        scn = _chain(n, ticks_ours * 0.01)
        p = scn.chain

        def controller(eng):
            tq, _ = chain_torques(list(eng.dtheta()), eng.has_hinge, p.ko, p.tau_max)
            return tq

        eng = ChainEngine(p)
        eng.kick(n // 2, 'displacement', 0.0, 1e-3)
        y0 = eng._y().copy()
        t0 = time.perf_counter()
        ours = []
        for _ in range(ticks_ours):
            eng.step(controller(eng))
            ours.append(eng.angles())
        wall_ours = time.perf_counter() - t0
        # reference: same initial state, Radau per tick, same torque law on the same angles
        ref = ChainEngine(p)
        ref._set_y(y0)
        t0 = time.perf_counter()
        refs = []
        for _ in range(ticks_ref):
            ref.motor = np.where(ref.has_hinge, np.asarray(controller(ref)), 0.0)
            sol = solve_ivp(lambda t, y: ref._rhs(y, False)[0], (0.0, p.control_period), ref._y(), method='Radau',
                            jac=lambda t, y: ref._rhs(y, True)[1], rtol=p.rtol, atol=p.rtol * p.arm_length)
            ref._set_y(sol.y[:, -1])
            ref.t += p.control_period
            refs.append(ref.angles())
        wall_ref = time.perf_counter() - t0
        diff = float(np.max(np.abs(np.array(ours[:ticks_ref]) - np.array(refs))))
        sim_ours = ticks_ours * p.control_period / wall_ours
        sim_ref = ticks_ref * p.control_period / wall_ref
        rows.append({'n_vertices': n, 'sim_s_per_wall_s': sim_ours, 'ticks_per_s': ticks_ours / wall_ours,
                     'radau_sim_s_per_wall_s': sim_ref, 'speedup_vs_radau': sim_ours / sim_ref,
                     'max_angle_diff_rad': diff, 'steps_per_tick': eng.stats.steps / ticks_ours,
                     'rtol': p.rtol})
    return {'bench': 'physics', 'scenario': BENCH_SCENARIO, 'rows': rows, 'backend': backend,
            'kernel_load_s': load_s, 'controller': _controller_cost(quick, rows),
            'targets': {'speedup_vs_radau_at_12': 20.0, 'ticks_per_s_at_22': 1000.0}}


#: The user controller whose cost ``bench physics`` sets beside the paper's law called directly.
BENCH_CONTROLLER = 'oddchain_nodes.controllers.delayed_odd:DelayedOdd'


def _controller_cost(quick: bool, rows: list[dict]) -> dict:
    """What a user controller costs per tick at N = 22 (a local run calls every vertex's law; a vertex
    process calls its own once), beside the paper's law called directly and the engine's own tick."""
    from sim_bridge.controller import VertexInfo, vertex_law
    from sim_bridge.torque_law import chain_torques
    n, calls = 22, 500 if quick else 5000
    p = _chain(n, 0.01).chain
    rng = np.random.default_rng(0)
    angles = [list(rng.normal(0.0, 0.2, n)) for _ in range(64)]
    hinge = [True] * n
    laws = [vertex_law(BENCH_CONTROLLER, {'delay_ticks': 5}, VertexInfo(i, n, p.control_period)) for i in range(n)]
    out = {'controller': BENCH_CONTROLLER, 'n_vertices': n}
    for name, kw in (('paper_law', {}), ('user_law', {'laws': laws})):
        t0 = time.perf_counter()
        for k in range(calls):
            chain_torques(angles[k % 64], hinge, p.ko, p.tau_max, tick=k, **kw)
        out[f'{name}_us_per_tick'] = (time.perf_counter() - t0) / calls * 1e6
    out['ratio'] = out['user_law_us_per_tick'] / out['paper_law_us_per_tick']
    engine = next(r for r in rows if r['n_vertices'] == n)
    out['engine_us_per_tick'] = 1e6 / engine['ticks_per_s']
    return out


#: Lockstep runs at these N, naive (an executor in every process) beside ours (own wait sets).
DDS_N = (4, 12, 22)
#: Searched for the largest N that holds a target: lockstep >= LOCKSTEP_TARGET ticks/s, and
#: realtime holding 100 Hz with p99 latency < REALTIME_P99_MS.
DDS_SEARCH_N = (4, 6, 8, 10, 12, 16, 22)
LOCKSTEP_TARGET = 200.0
REALTIME_P99_MS = 5.0
HOLD_TICKS_PER_S, HOLD_DELIVERED = 95.0, 0.95


def _progress(text: str, bench: str = 'dds') -> None:
    print(f'bench {bench}: {text}', file=sys.stderr, flush=True)


#: SCHED_FIFO priority of the "ours + FIFO" runs (run field rt_priority).
FIFO_PRIORITY = 10


def _dds_run(n: int, dur: float, clock: str, spin: str, rt_priority: int = 0) -> dict:
    """One run over DDS with the CPU time of the whole process group during its tick loop."""
    from .dds_run import run_dds
    import threading
    cpu: dict = {}

    def on_start(launcher) -> None:
        # The CPU of the whole process group between the bridge's first and last tick (start-up and
        # shutdown are not counted), read from /proc when the bridge logs those two moments.
        def watch() -> None:
            log = launcher.log_dir / 'chain_bridge.log'
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and 'end' not in cpu:
                text = log.read_text() if log.is_file() else ''
                for key, line in (('start', 'tick loop started'), ('end', 'tick loop ended')):
                    if key not in cpu and line in text:
                        cpu[key] = sum(_proc_cpu_s(pid) for pid in launcher.pids().values())
                time.sleep(0.02)        # 20 ms: a few ms of CPU at either end, next to 1-10 s of run
        threading.Thread(target=watch, daemon=True).start()

    ov = dict(_overrides(n, dur), rt_priority=rt_priority)
    out = run_dds(load(BENCH_SCENARIO, ov), ov, clock=clock, say=lambda s: None, spin=spin, on_start=on_start,
                  keep_files=False)
    ticks, wall = out.get('ticks', 0), out.get('wall_time_s') or 0.0
    loop_cpu = cpu['end'] - cpu['start'] if 'start' in cpu and 'end' in cpu else None
    r = {'n_vertices': n, 'spin': spin, 'clock': clock, 'rt_priority': out.get('rt_priority', 0), 'ticks': ticks, 'wall_time_s': wall,
         'ticks_per_s': ticks / wall if wall else 0.0, 'tick_timeouts': out.get('tick_timeouts'),
         'processes': out.get('processes'), 'error': out.get('error')}
    if ticks and wall and loop_cpu is not None:
        bridge = out.get('bridge_cpu_s', 0.0)
        r.update({'cpu_ms_per_tick': loop_cpu / ticks * 1e3, 'bridge_cpu_ms_per_tick': bridge / ticks * 1e3,
                  'vertex_cpu_ms_per_tick': (loop_cpu - bridge) / ticks / n * 1e3,
                  'cpu_share_of_2_cores': loop_cpu / (wall * 2)})
    if clock == 'realtime':
        r.update({'latency_ms': out.get('latency_ms'), 'torques_delivered_fraction': out.get('torques_delivered_fraction'),
                  'watchdog_events': out.get('watchdog_events'), 'overruns': out.get('overruns')})
        lat = out.get('latency_ms') or {}
        # Holding 100 Hz: the bridge's clock kept >= 95 ticks per wall second (a tick late by more than
        # a period re-bases the clock) and >= 95 % of the torques arrived.
        r['holds_100hz'] = bool(ticks and wall and ticks / wall >= HOLD_TICKS_PER_S
                                and (out.get('torques_delivered_fraction') or 0) >= HOLD_DELIVERED)
        r['meets_target'] = r['holds_100hz'] and lat.get('p99', 1e9) < REALTIME_P99_MS
    _progress(f'{clock} N = {n} ({spin}{", SCHED_FIFO" if r["rt_priority"] else ""}): {r["ticks_per_s"]:.0f} ticks/s' + (f', error: {r["error"]}' if r['error'] else ''))
    return r


def _proc_cpu_s(pid: int) -> float:
    """user + system CPU seconds of a live process (0 if it is gone)."""
    import os
    try:
        with open(f'/proc/{pid}/stat') as fh:
            f = fh.read().rsplit(')', 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return 0.0


def _pingpong(count: int) -> dict:
    """The cost of one DDS message between two processes, and of publish + take in one process."""
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    from .pingpong import in_process
    tmp = Path(tempfile.mkdtemp(prefix='oddchain-bench-pingpong-'))
    procs = [subprocess.Popen([sys.executable, '-m', 'oddchain_nodes.pingpong', '--ros-args', '-p', f'role:={role}',
                               '-p', f'count:={count}', '-p', f'result_path:={tmp / role}.json'],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for role in ('pong', 'ping')]
    for p in procs:
        try:
            p.wait(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    res = {role: json.loads((tmp / f'{role}.json').read_text()) for role in ('ping', 'pong')
           if (tmp / f'{role}.json').is_file()}
    shutil.rmtree(tmp, ignore_errors=True)
    if len(res) == 2:
        per_rt = sum(r['user_us_per_round_trip'] + r['sys_us_per_round_trip'] for r in res.values())
        res['cpu_us_per_message'] = per_rt / 2          # a round trip is two messages
        res['round_trip_us'] = res['ping']['round_trip_us']
    res['in_process_publish_take_us'] = in_process()
    return res


def wakeup_probe(duration_s: float, sleep_s: float = 0.002, priority: int = 0) -> dict:
    """How late this machine wakes a process that sleeps ``sleep_s`` again and again for ``duration_s``
    (nothing else of ours running): the floor under any realtime latency here. With ``priority`` > 0
    the calling thread sleeps at SCHED_FIFO that priority and is set back to normal scheduling after
    (processes started later do not inherit it); ``priority`` in the result is 0 where FIFO was
    refused. Times in ms; ``over_10ms_per_min`` / ``over_30ms_per_min``: wake-ups that late."""
    used = 0
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            used = priority
        except (PermissionError, OSError):
            pass
    late = []
    try:
        end = time.perf_counter() + duration_s
        while True:
            t = time.perf_counter()
            time.sleep(sleep_s)
            now = time.perf_counter()
            late.append((now - t - sleep_s) * 1e3)
            if now >= end:
                break
    finally:
        if used:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    a = np.asarray(late)
    per_min = 60.0 / duration_s
    return {'sleep_ms': sleep_s * 1e3, 'duration_s': duration_s, 'sleeps': len(late), 'priority': used,
            'median': float(np.median(a)), 'p99': float(np.percentile(a, 99)),
            'p999': float(np.percentile(a, 99.9)), 'max': float(a.max()),
            'over_10ms_per_min': float(np.sum(a > 10) * per_min), 'over_30ms_per_min': float(np.sum(a > 30) * per_min)}


def bench_dds(quick: bool) -> dict:
    """Lockstep ticks/s, naive beside ours; realtime at N = 22; the largest N holding each target; profile."""
    from .core.local_run import run_local
    dur = 1.0 if quick else 5.0
    rows, runs = [], {}
    for n in DDS_N:
        local = run_local(_chain(n, dur))
        naive, ours = _dds_run(n, dur, 'lockstep', 'executor'), _dds_run(n, dur, 'lockstep', 'waitset')
        fifo = _dds_run(n, dur, 'lockstep', 'waitset', FIFO_PRIORITY)
        runs[n] = fifo if fifo['rt_priority'] else ours
        tps = ours['ticks_per_s']
        rows.append({'n_vertices': n, 'lockstep_ticks_per_s': tps, 'ratio_to_realtime': tps / 100.0,
                     'naive_ticks_per_s': naive['ticks_per_s'],
                     'ratio_to_naive': tps / naive['ticks_per_s'] if naive['ticks_per_s'] else None,
                     'local_physics_ticks_per_s': local.summary['ticks'] / local.summary['wall_time_s'],
                     'tick_timeouts': ours['tick_timeouts'], 'processes': ours['processes'],
                     'cpu_ms_per_tick': ours.get('cpu_ms_per_tick'),
                     'bridge_cpu_ms_per_tick': ours.get('bridge_cpu_ms_per_tick'),
                     'vertex_cpu_ms_per_tick': ours.get('vertex_cpu_ms_per_tick'),
                     'cpu_share_of_2_cores': ours.get('cpu_share_of_2_cores'),
                     'fifo_ticks_per_s': fifo['ticks_per_s'] if fifo['rt_priority'] else None,
                     'naive': naive, 'fifo': fifo, 'error': ours.get('error')})
    rt_naive, rt = _dds_run(22, dur, 'realtime', 'executor'), _dds_run(22, dur, 'realtime', 'waitset')
    rt_fifo = _dds_run(22, dur, 'realtime', 'waitset', FIFO_PRIORITY)
    best_prio = FIFO_PRIORITY if rt_fifo['rt_priority'] else 0      # the search uses the best we have
    # The largest N that holds each target (ours), from the smallest N up, stopping at the first miss.
    search = [] if quick else DDS_SEARCH_N
    found = {'lockstep': [], 'realtime': []}
    largest = {'lockstep': None, 'realtime_100hz': None, 'realtime_p99': None}
    for n in search:
        r = runs.get(n) or _dds_run(n, dur, 'lockstep', 'waitset', best_prio)
        found['lockstep'].append(r)
        if r['ticks_per_s'] < LOCKSTEP_TARGET:
            break
        largest['lockstep'] = n
    p99_ok = True                         # every N so far also had p99 < 5 ms
    for n in search:
        r = (rt_fifo if best_prio else rt) if n == 22 else _dds_run(n, dur, 'realtime', 'waitset', best_prio)
        found['realtime'].append(r)
        if not r.get('holds_100hz'):
            break
        largest['realtime_100hz'] = n
        p99_ok = p99_ok and bool(r.get('meets_target'))
        if p99_ok:
            largest['realtime_p99'] = n
    _progress('profile: one message between two processes')
    profile = _pingpong(500 if quick else 3000)
    profile['wakeup_overshoot_ms'] = wakeup_probe(1.0)
    realtime = {'n_vertices': 22, 'latency_ms': rt.get('latency_ms'),
                'torques_delivered_fraction': rt.get('torques_delivered_fraction'),
                'watchdog_events': rt.get('watchdog_events'), 'overruns': rt.get('overruns'),
                'ticks_per_s': rt['ticks_per_s'], 'holds_100hz': rt.get('holds_100hz'),
                'cpu_share_of_2_cores': rt.get('cpu_share_of_2_cores'), 'naive': rt_naive, 'fifo': rt_fifo,
                'error': rt.get('error')}
    return {'bench': 'dds', 'scenario': BENCH_SCENARIO, 'duration_s': dur, 'lockstep': rows, 'realtime': realtime,
            'fifo_priority': best_prio, 'search': found, 'largest_n_lockstep_200': largest['lockstep'],
            'largest_n_realtime_100hz': largest['realtime_100hz'], 'largest_n_realtime_p99_5ms': largest['realtime_p99'],
            'profile': profile,
            'baseline_naive_reported': {'lockstep_ticks_per_s_4': 203, 'lockstep_ticks_per_s_12': 66,
                                        'realtime_22_latency_median_ms': 41, 'realtime_22_latency_p99_ms': 145},
            'targets': {'lockstep_ticks_per_s_4': 600, 'lockstep_ticks_per_s_12': LOCKSTEP_TARGET,
                        'realtime_22_p99_ms': REALTIME_P99_MS}}


#: The N = 22 realtime message load (encoders, angles, torques, state at 100 Hz, markers at 50 fps).
RECORDER_SCALES = (1.0, 2.0, 5.0, 7.5, 10.0, 15.0, 20.0)


def bench_recorder(quick: bool) -> dict:
    """The recorder against the N = 22 realtime load and multiples of it, over DDS, until the first loss.

    Each step: a load-generator process (loadgen) and the recorder process, launched together;
    zero loss = every published message is in the file and no sequence gap was seen; a step holds
    when it lost nothing and the generator offered >= MIN_OFFERED of the target rate. Two sweeps:
    best effort (the QoS of a realtime run, the headline) and reliable (a lockstep run's). Also the
    MCAP writer alone (no DDS) on the same message mix, to show where the limit is.
    """
    import tempfile
    from pathlib import Path

    from .core.mcap_io import McapRecorder
    from .loadgen import TICK_RATE, expected, publishes_at, topics
    n = 22
    tmp = Path(tempfile.mkdtemp(prefix='oddchain-bench-recorder-'))
    tops = topics(n)
    # 1. the writer alone
    from rclpy.serialization import serialize_message
    mix = [(t, serialize_message(expected(t, k, n))) for k in range(4) for t in tops if publishes_at(t, k)]
    rec = McapRecorder(tmp / 'writer.mcap', fsync=False)
    for t, ty in tops.items():
        rec.add_topic(t, ty, '')
    count = 20000 if quick else 200000
    t0 = time.perf_counter()
    for k in range(count):
        t, d = mix[k % len(mix)]
        rec.write(t, d, k, k, k // len(mix) + 1, 1)
    st = rec.close()
    wall = time.perf_counter() - t0
    writer = {'messages_per_s': count / wall, 'mb_per_s': st['bytes'] / wall / 1e6,
              'file_mb': (tmp / 'writer.mcap').stat().st_size / 1e6, 'message_mb': st['bytes'] / 1e6}
    (tmp / 'writer.mcap').unlink()
    per_tick = sum(1 for k in range(2) for t in tops if publishes_at(t, k)) / 2
    load_1x = per_tick * TICK_RATE
    # 2. over DDS, step by step: the realtime QoS (best effort, as realtime runs record), then reliable
    dur = 1.0 if quick else 3.0
    scales = (1.0, 10.0) if quick else RECORDER_SCALES
    sweeps = {qos: _recorder_sweep(tmp, tops, n, dur, scales, load_1x, reliable=qos == 'reliable')
              for qos in ('best_effort', 'reliable')}
    out = {'bench': 'recorder', 'n_vertices': n, 'load_1x_messages_per_s': load_1x, 'duration_s': dur,
           'writer_only': writer, 'min_offered_fraction': MIN_OFFERED}
    for qos, rows in sweeps.items():
        ok = [r for r in rows if r.get('held')]
        best = max(ok, key=lambda r: r['scale']) if ok else None
        out[qos] = {'dds': rows, 'max_zero_loss_scale': best['scale'] if best else 0.0,
                    'max_zero_loss_messages_per_s': best['published_messages_per_s'] if best else 0.0,
                    'first_miss_scale': next((r['scale'] for r in rows if not r.get('held')), None)}
    out.update(out['best_effort'])          # the headline: the QoS of a realtime run
    out['target_scale'] = 10.0
    if not any('error' in r for rows in sweeps.values() for r in rows):
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)     # the logs stay only where a step failed
    return out


#: A step holds only if the generator offered at least this fraction of its target rate.
MIN_OFFERED = 0.95


def _recorder_sweep(tmp, tops: dict, n: int, dur: float, scales, load_1x: float, reliable: bool) -> list[dict]:
    """Load generator + recorder at each scale until the first step that loses or is not offered."""
    from .dds_profile import fresh_domain_id
    from .launcher import Interrupted, Launcher, NodeSpec
    rows = []
    flag = 'true' if reliable else 'false'
    for scale in scales:
        tag = f'{"rel" if reliable else "be"}{scale:g}'
        out = tmp / f'{tag}.mcap'
        lg_res, rec_res = tmp / f'lg-{tag}.json', tmp / f'rec-{tag}.json'
        lg = NodeSpec('/bench/loadgen', [sys.executable, '-m', 'oddchain_nodes.loadgen', '--ros-args',
                                         '-p', f'n_vertices:={n}', '-p', f'scale:={scale}', '-p', f'duration:={dur}',
                                         '-p', f'reliable:={flag}', '-p', f'result_path:={lg_res}'], main=True)
        rc = NodeSpec('/chain/recorder', [sys.executable, '-m', 'oddchain_nodes.recorder_node', '--ros-args',
                                          '-p', f'output:={out}', '-p', f'stats_path:={rec_res}', '-p', f'reliable:={flag}',
                                          '-p', 'topics:=[' + ','.join(f'{t}={ty}' for t, ty in tops.items()) + ']'])
        # A closed experiment: its own domain, on ports no earlier (killed) process left behind.
        domain = fresh_domain_id()
        lg.env['ROS_DOMAIN_ID'] = rc.env['ROS_DOMAIN_ID'] = str(domain)
        launcher = Launcher([lg, rc], tmp / 'logs', say=lambda s: None)
        code = launcher.run(timeout=dur * 4 + 60)
        if launcher.interrupted_by:                      # Ctrl-C: the benchmark stops, not just this step
            raise Interrupted(launcher.interrupted_by)
        if code != 0 or not lg_res.is_file() or not rec_res.is_file():
            rows.append({'scale': scale, 'error': f'launch failed (exit {code}); logs in {tmp / "logs"}'})
            break
        a, b = json.loads(lg_res.read_text()), json.loads(rec_res.read_text())
        missing = a['messages'] - b['messages']
        target = load_1x * scale
        row = {'scale': scale, 'qos': 'reliable' if reliable else 'best_effort', 'domain_id': domain,
               'target_messages_per_s': target,
               'published_messages_per_s': a['messages_per_s'], 'offered_fraction': a['messages_per_s'] / target,
               'published': a['messages'], 'recorded': b['messages'], 'lost_sequence_gaps': b['lost'],
               'missing': missing, 'zero_loss': missing == 0 and b['lost'] == 0,
               'mb_per_s': b['bytes'] / a['wall_s'] / 1e6, 'file_mb': out.stat().st_size / 1e6,
               'message_mb': b['bytes'] / 1e6}
        row['held'] = row['zero_loss'] and row['offered_fraction'] >= MIN_OFFERED
        rows.append(row)
        out.unlink()
        if not row['held']:
            break
    return rows


#: The HoughCircles baseline's parameters: the most accurate of the settings we tried on these
#: frames (param1 60/100, param2 5/8/10, ROI 20/30 px, dp 0.5/1; 2026-12-12).
HOUGH = {'param1': 60, 'param2': 8, 'roi_px': 20}


def tracker_frames(n: int, count: int, seed: int = 1):
    """Rendered 1920 x 1080 frames (noise, blur, illumination gradient) of an n-vertex chain snapping
    through a buckled shape, with the true marker centres [px]."""
    from .core.camera import CameraModel, Renderer
    model = CameraModel(seed=seed)
    ren = Renderer(model)
    s = np.arange(n) * 0.075
    frames, truth = [], []
    for k in range(count):
        t = k / model.fps
        y = 0.08 * np.sin(np.pi * s / s[-1]) * np.cos(2 * np.pi * 0.7 * t) + 0.003 * np.sin(7 * t + s)
        p = np.column_stack([s - s.mean(), y])
        frames.append(ren.render(p))
        truth.append(model.calibration.to_pixels(p))
    return model, frames, truth


def _pixel_errors(results, truth) -> np.ndarray:
    """Every marker's distance [px] from its true centre, over all frames."""
    return np.concatenate([np.linalg.norm(x.px - tp, axis=1) for x, tp in zip(results, truth)])


#: The snapping truss filmed at this frame rate: its markers move up to ~30 mm between two frames.
SNAP_FPS = 25.0


def snap_frames(duration: float):
    """Rendered frames of the truss scenario snapping (a local run) at SNAP_FPS, with the true centres [px]."""
    from .core.camera import CameraModel, Renderer
    from .core.local_run import run_local
    scn = load('truss', {'duration': str(duration)})
    pos = np.asarray(run_local(scn).recording.positions)[::int(round(1 / (SNAP_FPS * scn.chain.control_period)))]
    model = CameraModel(seed=6)
    ren = Renderer(model)
    return model, [ren.render(p) for p in pos], [model.calibration.to_pixels(p) for p in pos]


def _snap_row(quick: bool) -> dict:
    """Our tracker on the snapping truss with and without the re-centring of far-off markers."""
    from .core.tracker import MarkerTracker
    model, frames, truth = snap_frames(3.0 if quick else 6.0)
    out = {'frames': len(frames), 'fps_filmed': SNAP_FPS,
           'max_move_per_frame_mm': float(np.max(np.linalg.norm(np.diff(truth, axis=0), axis=2)))
           * model.calibration.metres_per_pixel * 1e3}
    for name, frac in (('recentred', None), ('not_recentred', float('inf'))):
        tr = MarkerTracker(4, model.marker_radius_px, recentre_fraction=frac)
        res = [tr.initialise(frames[0])]
        t0 = time.perf_counter()
        res += [tr.update(f) for f in frames[1:]]
        wall = time.perf_counter() - t0
        err = _pixel_errors(res, truth)
        mm = model.calibration.metres_per_pixel * 1e3
        out[name] = {'fps': (len(frames) - 1) / wall, 'median_error_mm': float(np.median(err)) * mm,
                     'max_error_mm': float(np.max(err)) * mm}
    return out


def bench_tracker(quick: bool) -> dict:
    import cv2
    from .core.tracker import HoughTracker, MarkerTracker
    cv2.setNumThreads(1)                         # one core, as the target says
    rows = []
    count = 40 if quick else 200
    for n in (12, 22):
        model, frames, truth = tracker_frames(n, count)
        r = model.marker_radius_px
        out = {}
        for name in ('ours', 'hough'):
            if name == 'ours':
                tr = MarkerTracker(n, r)
                first = tr.initialise(frames[0])
            else:
                tr = HoughTracker(n, r, roi_px=HOUGH['roi_px'])
                tr.param1, tr.param2 = HOUGH['param1'], HOUGH['param2']
                first = tr.initialise(frames[0], truth[0])     # the baseline is given the true start
            res = [first]
            t0 = time.perf_counter()
            for f in frames[1:]:
                res.append(tr.update(f))
            wall = time.perf_counter() - t0
            err = _pixel_errors(res, truth)
            swaps = sum(int(np.any(np.argmin(np.linalg.norm(x.px[:, None] - tp[None], axis=2), axis=1) != x.ids))
                        for x, tp in zip(res, truth))
            out[name] = {'fps': (len(frames) - 1) / wall, 'median_error_px': float(np.median(err)),
                         'p95_error_px': float(np.percentile(err, 95)),
                         'median_error_mm': float(np.median(err)) * model.calibration.metres_per_pixel * 1e3,
                         'valid_fraction': float(np.mean([x.valid.mean() for x in res])), 'frames_with_id_swap': swaps}
        rows.append({'n_markers': n, 'frames': count, 'ours': out['ours'], 'hough': out['hough'],
                     'speedup_vs_hough': out['ours']['fps'] / out['hough']['fps']})
    return {'bench': 'tracker', 'resolution': [1920, 1080], 'metres_per_pixel': 1e-3, 'threads': 1,
            'hough_parameters': HOUGH, 'rows': rows, 'snapping_truss': _snap_row(quick),
            'targets': {'fps': 200, 'speedup_vs_hough': 3.0, 'median_error_px': 0.1, 'median_error_mm': 0.8}}


RESPONSE_RUNS, RESPONSE_RUNS_QUICK = 10, 3


def bench_response(quick: bool) -> dict:
    """The response-time scenario over DDS, realtime, RESPONSE_RUNS times, and once in lockstep."""
    from .core.analysis import PAPER_RESPONSE_BOUND
    from .dds_run import run_dds
    scn = load('response-time', {})

    def one(clock: str) -> dict:
        out = run_dds(scn, {}, clock=clock, say=lambda s: None, keep_files=False)
        return {k: out.get(k) for k in ('response_time_s', 'response_within_paper_bound', 'latency_ms',
                                         'overruns', 'torques_delivered_fraction', 'error')}
    n_runs = RESPONSE_RUNS_QUICK if quick else RESPONSE_RUNS
    # The machine alone first, for as long as the runs tick: its own wake-up stalls beside the runs'
    # latency maxima (1 ms sleeps, normal scheduling and SCHED_FIFO where allowed).
    span = n_runs * float(scn.run['duration'])
    _progress(f'the machine alone: a 1 ms sleep loop for {span:g} s, normal and SCHED_FIFO {FIFO_PRIORITY}', 'response')
    machine = {'normal': wakeup_probe(span, 0.001), 'fifo': wakeup_probe(span, 0.001, FIFO_PRIORITY)}
    rows = []
    for i in range(n_runs):
        rows.append(one('realtime'))
        r = rows[-1]['response_time_s']
        _progress(f'realtime run {i + 1}: '
                  + (f'{r * 1e3:.0f} ms' if r is not None else f'no response ({rows[-1].get("error")})'), 'response')
    times = [r['response_time_s'] for r in rows if r['response_time_s'] is not None]
    period = scn.chain.control_period
    return {'bench': 'response', 'runs': rows, 'lockstep': one('lockstep'), 'control_period_s': period,
            'paper_bound_s': PAPER_RESPONSE_BOUND, 'machine_wakeup_ms': machine,
            'median_s': float(np.median(times)) if times else None, 'max_s': max(times) if times else None,
            'within_bound_fraction': sum(1 for r in rows if r.get('response_within_paper_bound')) / len(rows)}


#: The announcement period the discovery bench sets beside Fast DDS's default [s] (dds_profile.ANNOUNCEMENT_S
#: says why runs keep the default).
TRIAL_ANNOUNCEMENT_S = 0.25


def _fresh_run_env(settings: dict[str, str]) -> dict[str, str]:
    """The environment of a discovery bench's run: this one with ``settings``, on a domain no port of
    which exists (``fresh_domain_id``), and no profiles file inherited (each process writes its own)."""
    from .dds_profile import fresh_domain_id
    env = dict(os.environ, **settings, ROS_DOMAIN_ID=str(fresh_domain_id()))
    env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    return env


def discovery_probe(topics: list[str], timeout: float) -> dict:
    """What a process that joins a running run sees (run in a fresh process, with plain rclpy and no
    profile of ours, as a user's own tool would be): the time from its node's creation until each of
    ``topics`` has a publisher on its graph [s] (None: not within ``timeout``)."""
    import rclpy
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'])
    try:
        node = rclpy.create_node(f'discovery_probe_{os.getpid()}', start_parameter_services=False)
        t0 = time.monotonic()
        seen: dict[str, float] = {}
        while len(seen) < len(topics) and time.monotonic() - t0 < timeout:
            for t in topics:
                if t not in seen and node.count_publishers(t) > 0:
                    seen[t] = time.monotonic() - t0
            time.sleep(0.005)
        return {'seen_s': {t: seen.get(t) for t in topics},
                'all_s': max(seen.values()) if len(seen) == len(topics) else None}
    finally:
        from .take_loop import shut_down_rclpy
        shut_down_rclpy()


def bench_discovery(quick: bool) -> dict:
    """A realtime truss over DDS run twice, its processes announcing themselves at Fast DDS's default
    period (what runs use) and at TRIAL_ANNOUNCEMENT_S, each on a fresh domain; while each runs, new
    processes join one after another (``discovery_probe``) and time how long until they see every
    publisher of the run (the bridge's state, every vertex's angle and torque)."""
    import shutil
    import signal
    import subprocess
    import tempfile
    from pathlib import Path

    from sim_bridge.topics import STATE_TOPIC, angle_topic, torque_topic

    from .dds_profile import ANNOUNCEMENT_ENV, initial_announcements
    n_probes = 4 if quick else 10
    n = load('truss').chain.n_vertices
    topics = [STATE_TOPIC] + [f(i) for i in range(n) for f in (angle_topic, torque_topic)]
    code = ('import json, sys; from oddchain_nodes.bench import discovery_probe; '
            'print(json.dumps(discovery_probe(json.loads(sys.argv[1]), 20.0)))')
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix='oddchain-bench-discovery-'))
    try:
        for label, period in (('Fast DDS default', 0.0), (f'{TRIAL_ANNOUNCEMENT_S:g} s', TRIAL_ANNOUNCEMENT_S)):
            env = _fresh_run_env({ANNOUNCEMENT_ENV: repr(period)})
            work = tmp / label.replace(' ', '_')
            run = subprocess.Popen([sys.executable, '-m', 'oddchain_nodes.cli', 'run', 'truss', '--clock', 'realtime',
                                    '--duration', '600', '--json', '--work-dir', str(work)], env=env,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            probes = []
            try:
                log = work / 'logs' / 'chain_bridge.log'
                deadline = time.monotonic() + 120
                while not (log.is_file() and 'first tick done' in log.read_text()):
                    if run.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(f'bench discovery: the truss run ({label}) did not start (exit {run.poll()})')
                    time.sleep(0.05)
                # Every participant has announced itself at least once, and the run's first announcements
                # (INITIAL_ANNOUNCEMENTS, from each process's start) are over: the joiners see the period.
                count, period_first = initial_announcements()
                time.sleep(max(1.0, count * period_first))
                for k in range(n_probes):
                    out = subprocess.run([sys.executable, '-c', code, json.dumps(topics)], env=env,
                                         capture_output=True, text=True, timeout=120)
                    probes.append(json.loads(out.stdout.strip().splitlines()[-1])['all_s'] if out.returncode == 0
                                  else None)
                    _progress(f'{label}: probe {k + 1}/{n_probes} saw every publisher after '
                              + (f'{probes[-1]:.3f} s' if probes[-1] is not None else 'more than 20 s'), 'discovery')
            finally:
                if run.poll() is None:
                    run.send_signal(signal.SIGINT)
                    try:
                        run.wait(timeout=60)
                    except subprocess.TimeoutExpired:
                        run.kill()
                        run.wait()
            got = [p for p in probes if p is not None]
            rows.append({'setting': label, 'announcement_period_s': period or 3.0, 'probes': probes,
                         'median_s': float(np.median(got)) if got else None, 'max_s': max(got) if got else None,
                         'missed': len(probes) - len(got)})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    base, trial = rows
    ratio = (base['median_s'] / trial['median_s']) if base['median_s'] and trial['median_s'] else None
    return {'bench': 'discovery', 'scenario': 'truss', 'clock': 'realtime', 'topics': len(topics),
            'probes_per_setting': n_probes, 'rows': rows, 'median_ratio_default_over_trial': ratio,
            'startup': bench_startup(3 if quick else 8)}


def _log_time(log, text: str) -> float | None:
    """The wall-clock time [s since the epoch] of the first line of a node's log that has ``text``."""
    for line in log.read_text(errors='replace').splitlines() if log.is_file() else ():
        if text in line:
            return float(line.split('[')[2].split(']')[0])
    return None


def bench_startup(runs: int) -> dict:
    """``runs`` lockstep walkers over DDS (7 processes, 1 s simulated) with the first announcements
    runs use (dds_profile.INITIAL_ANNOUNCEMENTS; 'trial' in the field names) and as many with Fast
    DDS's (5 at 0.1 s), alternating, each on a fresh domain: the time from the launch until the bridge's
    tick 0 [s]."""
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    from .dds_profile import INITIAL_ANNOUNCEMENTS, INITIAL_ANNOUNCEMENTS_ENV
    count, period = INITIAL_ANNOUNCEMENTS
    settings = ((f'{count} at {period:g} s', f'{count},{period!r}'), ('Fast DDS default', '0'))
    times: dict[str, list] = {label: [] for label, _ in settings}
    tmp = Path(tempfile.mkdtemp(prefix='oddchain-bench-startup-'))
    try:
        for k in range(runs):
            for label, value in settings:
                env = _fresh_run_env({INITIAL_ANNOUNCEMENTS_ENV: value})
                work = tmp / f'{k}-{value.replace(",", "x")}'
                t0 = time.time()
                out = subprocess.run([sys.executable, '-m', 'oddchain_nodes.cli', 'run', 'walker', '--clock', 'lockstep',
                                      '--duration', '1', '--json', '--work-dir', str(work)], env=env,
                                     capture_output=True, text=True, timeout=300)
                t_tick = _log_time(work / 'logs' / 'chain_bridge.log', 'tick loop started')
                times[label].append(t_tick - t0 if out.returncode == 0 and t_tick is not None else None)
                got = times[label][-1]
                _progress(f'start-up {k + 1}/{runs}, {label}: tick 0 '
                          + (f'{got:.2f} s after the launch' if got is not None else f'not reached (exit {out.returncode})'),
                          'discovery')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rows = []
    for label, value in settings:
        got = [t for t in times[label] if t is not None]
        rows.append({'setting': label, 'initial_announcements': [count, period] if value != '0' else [5, 0.1],
                     'launch_to_tick0_s': times[label], 'median_s': float(np.median(got)) if got else None,
                     'max_s': max(got) if got else None, 'failed': len(times[label]) - len(got)})
    trial, default = rows
    ratio = default['median_s'] / trial['median_s'] if trial['median_s'] and default['median_s'] else None
    return {'scenario': 'walker', 'clock': 'lockstep', 'processes': 7, 'runs_per_setting': runs, 'rows': rows,
            'median_ratio_default_over_trial': ratio}


#: Simulated seconds of each ``bench link`` run (1000 ticks).
LINK_RUN_S = 10.0
#: The links of ``bench link``: one host (every process on this host's SHM), two hosts over a plain
#: veth, two hosts over a veth shaped by ``netns.LOSSY``.
LINKS = ('one host', 'plain', 'shaped')


def _link_run(link: str, heartbeat: str) -> dict:
    """One lockstep truss of ``bench link`` over ``link`` with ``$ODDCHAIN_DDS_HEARTBEAT_S`` = ``heartbeat``,
    on a fresh domain: its summary's figures and the link's packet counts."""
    import subprocess

    from . import netns
    from .dds_profile import HEARTBEAT_ENV, fresh_domain_id
    env = {HEARTBEAT_ENV: heartbeat, 'ROS_DOMAIN_ID': str(fresh_domain_id())}
    counts = {'sent_packets': 0, 'dropped_packets': 0}
    if link == 'one host':
        r = subprocess.run([sys.executable, '-m', 'oddchain_nodes.cli', 'run', 'truss', '--duration', repr(LINK_RUN_S),
                            '--json'], env=dict(os.environ, **env), capture_output=True, text=True, timeout=400)
        out = json.loads(r.stdout) if r.returncode == 0 else {'error': r.stderr[-2000:] or f'exit {r.returncode}'}
    else:
        with netns.two_hosts() as hosts:
            if link == 'shaped':
                netns.shape(hosts, **netns.LOSSY)
            out = netns.split_truss(hosts, LINK_RUN_S, **env)
            counts = netns.link_counts(hosts)
    return {'ticks': out.get('ticks'), 'loop_s': out.get('wall_time_s'), 'resends': out.get('tick_resends'),
            'timeouts': out.get('tick_timeouts'), 'absent': out.get('absent_vertices'),
            'error': (out.get('error') or '')[-300:] or None,
            'sent_packets': counts['sent_packets'], 'dropped_packets': counts['dropped_packets']}


def _link_run_ok(r: dict) -> bool:
    return r['error'] is None and r['loop_s'] is not None


def _link_run_text(link: str, r: dict) -> str:
    if not _link_run_ok(r):
        return f'failed: {r["error"]}'
    text = f'{r["ticks"]} ticks in {r["loop_s"]:.2f} s, {r["resends"]} resends, {r["timeouts"]} timeouts'
    if link != 'one host':
        text += f', {r["dropped_packets"]} of {r["sent_packets"] + r["dropped_packets"]} packets dropped'
    return text


def bench_link(quick: bool) -> dict:
    """A lockstep truss, its reliable writers' heartbeat at Fast DDS's 3 s and at
    dds_profile.MULTIHOST_HEARTBEAT_S (what a run over several hosts uses), runs alternating: on one
    host (SHM, where runs keep Fast DDS's period: the cost there), split over two network namespaces
    (vertices 2-3 on host B, over UDPv4: ``netns``) joined by a plain link (the cost) and by one
    shaped to drop packets (``netns.LOSSY``: what the period repairs). Per run: the tick loop's wall time,
    the bridge's tick resends and timeouts, the vertices declared absent at the end, and the link's
    packets and drops."""
    from . import netns
    from .dds_profile import FASTDDS_HEARTBEAT_S, MULTIHOST_HEARTBEAT_S
    why = netns.available()
    if why:
        raise SystemExit(f'bench link: {why}')
    runs = 2 if quick else 4
    settings = ((f'Fast DDS {FASTDDS_HEARTBEAT_S:g} s', '0', FASTDDS_HEARTBEAT_S),
                (f'{MULTIHOST_HEARTBEAT_S:g} s', repr(MULTIHOST_HEARTBEAT_S), MULTIHOST_HEARTBEAT_S))
    rows = []
    for link in LINKS:
        got: dict[str, list] = {label: [] for label, _, _ in settings}
        for k in range(runs):
            for label, value, _ in settings:
                r = _link_run(link, value)
                got[label].append(r)
                _progress(f'{link}, {label}, run {k + 1}/{runs}: {_link_run_text(link, r)}', 'link')
        for label, _, period in settings:
            ok = [r for r in got[label] if _link_run_ok(r)]
            loop = float(np.median([r['loop_s'] for r in ok])) if ok else None
            ticks = float(np.median([r['ticks'] for r in ok])) if ok else None
            sent = sum(r['sent_packets'] + r['dropped_packets'] for r in ok)
            rows.append({'link': link, 'setting': label, 'heartbeat_s': period, 'runs': got[label],
                         'median_loop_s': loop, 'median_ticks_per_s': ticks / loop if ok and loop else None,
                         'resends': sum(r['resends'] or 0 for r in ok), 'timeouts': sum(r['timeouts'] or 0 for r in ok),
                         'runs_with_absent_vertices': sum(bool(r['absent']) for r in ok),
                         'drop_fraction': sum(r['dropped_packets'] for r in ok) / sent if sent else 0.0,
                         'failed': len(got[label]) - len(ok)})
    return {'bench': 'link', 'scenario': 'truss', 'clock': 'lockstep', 'duration_s': LINK_RUN_S,
            'runs_per_setting': runs, 'shape': netns.LOSSY, 'rows': rows}


def _print(res: dict) -> None:
    if res['bench'] == 'link':
        print(f'bench link: lockstep truss, {res["duration_s"]:g} s simulated, {res["runs_per_setting"]} runs per '
              'setting alternating; one host: every process on this host (SHM); plain, shaped: vertices 2-3 in '
              'another network namespace (UDPv4 over a veth), shaped: tbf '
              f'{res["shape"]["rate"]}, burst {res["shape"]["burst"]} B, latency {res["shape"]["latency"]}')
        print(f'  {"link":8s} {"heartbeat":>13s} {"ticks/s":>8s} {"loop s":>7s} {"resends":>8s} {"timeouts":>9s} '
              f'{"absent":>7s} {"dropped":>8s}')
        for r in res['rows']:
            tps = f'{r["median_ticks_per_s"]:.0f}' if r['median_ticks_per_s'] else '-'
            loop = f'{r["median_loop_s"]:.2f}' if r['median_loop_s'] else '-'
            print(f'  {r["link"]:8s} {r["setting"]:>13s} {tps:>8s} {loop:>7s} {r["resends"]:>8d} {r["timeouts"]:>9d} '
                  f'{r["runs_with_absent_vertices"]:>7d} '
                  + (f'{100 * r["drop_fraction"]:>7.1f}%' if r['link'] != 'one host' else f'{"-":>8s}')
                  + (f'  ({r["failed"]} runs failed)' if r['failed'] else ''))
        for base, short in zip(res['rows'][::2], res['rows'][1::2]):      # per link: Fast DDS's, then ours
            if base['median_loop_s'] and short['median_loop_s']:
                print(f'  {base["link"]} link: tick loop time, short heartbeat / Fast DDS\'s = '
                      f'{short["median_loop_s"] / base["median_loop_s"]:.2f}')
        print('  (ticks/s: median over the runs; resends, timeouts: sums; absent: runs that ended with a vertex '
              'declared absent)')
        return
    if res['bench'] == 'discovery':
        print(f'a process joining a realtime truss over DDS: seconds until it sees all {res["topics"]} publishers '
              f'({res["probes_per_setting"]} joiners per setting, one after another)')
        for r in res['rows']:
            f = lambda v: f'{v:.3f}' if v is not None else '  -  '        # noqa: E731
            print(f'  {r["setting"]:17s} (announces every {r["announcement_period_s"]:g} s): median {f(r["median_s"])} s, '
                  f'max {f(r["max_s"])} s' + (f', {r["missed"]} saw not all within 20 s' if r['missed'] else ''))
        if res['median_ratio_default_over_trial']:
            print(f'  median, default / {res["rows"][1]["setting"]}: {res["median_ratio_default_over_trial"]:.1f}x')
        st = res['startup']
        print(f'a lockstep walker over DDS ({st["processes"]} processes): seconds from the launch to tick 0 '
              f'({st["runs_per_setting"]} runs per setting, alternating), by the processes\' first announcements')
        for r in st['rows']:
            f = lambda v: f'{v:.2f}' if v is not None else ' - '        # noqa: E731
            print(f'  {r["setting"]:17s}: median {f(r["median_s"])} s, max {f(r["max_s"])} s; runs: '
                  + ' '.join(f(t) for t in r['launch_to_tick0_s']) + (f' ({r["failed"]} failed)' if r['failed'] else ''))
        if st['median_ratio_default_over_trial']:
            print(f'  median, default / {st["rows"][0]["setting"]}: {st["median_ratio_default_over_trial"]:.2f}x')
        return
    if res['bench'] == 'response':
        b, per = res['paper_bound_s'], res['control_period_s']
        print(f'bench response: 2-unit impulse test (response-time scenario), DDS realtime, {len(res["runs"])} runs; '
              f'resolution one tick ({per * 1e3:g} ms); within the bound = response + one tick <= {b * 1e3:g} ms')
        print(f'{"run":>4} {"response ms":>12} {"/ bound":>8} {"within":>7} {"latency median ms":>18} {"p99":>6} '
              f'{"max":>6} {"overruns":>9}')
        for i, r in enumerate(res['runs'], 1):
            lat = r.get('latency_ms') or {}
            t = r['response_time_s']
            print(f'{i:>4} {"-" if t is None else f"{t * 1e3:.0f}":>12} {"-" if t is None else f"{t / b:.2f}":>8} '
                  f'{"yes" if r.get("response_within_paper_bound") else "no":>7} {lat.get("median", 0):>18.1f} '
                  f'{lat.get("p99", 0):>6.1f} {lat.get("max", 0):>6.1f} {r.get("overruns") or 0:>9}')
        ls = res['lockstep']['response_time_s']
        med, mx = res['median_s'], res['max_s']
        print(f'realtime: median {med * 1e3:.0f} ms ({med / b:.2f} of the bound), max {mx * 1e3:.0f} ms '
              f'({mx / b:.2f}), within the bound in {res["within_bound_fraction"] * 100:.0f} % of the runs'
              if med is not None else 'realtime: no run responded')
        print(f'lockstep: {ls * 1e3:.0f} ms (the torque reacts in the kick\'s own tick by construction)'
              if ls is not None else 'lockstep: no response')
        print(f'paper (Methods, Fig. ResponseTime): a conservative upper bound of {b * 1e3:g} ms on the robot')
        m = res['machine_wakeup_ms']

        def probe_line(w):
            return (f'late by median {w["median"]:.2f} ms, p99 {w["p99"]:.1f}, p99.9 {w["p999"]:.1f}, max {w["max"]:.1f} ms; '
                    f'{w["over_10ms_per_min"]:.0f} wake-ups > 10 ms and {w["over_30ms_per_min"]:.0f} > 30 ms per minute')
        w = m['normal']
        print(f'machine alone (a {w["sleep_ms"]:g} ms sleep loop for {w["duration_s"]:g} s, as long as the runs tick, '
              f'nothing of ours running): {probe_line(w)}')
        print(f'  at SCHED_FIFO {m["fifo"]["priority"]}: {probe_line(m["fifo"])}' if m['fifo']['priority']
              else '  at SCHED_FIFO: refused here (no CAP_SYS_NICE)')
        maxima = [r['latency_ms']['max'] for r in res['runs'] if r.get('latency_ms')]
        if maxima:
            stall = max(m['normal']['max'], m['fifo']['max'])
            print(f'runs\' message latency maxima {min(maxima):.1f}-{max(maxima):.1f} ms: the largest is '
                  f'{max(maxima) / stall:.2f}x the machine\'s own largest stall ({stall:.1f} ms)')
        return
    if res['bench'] == 'tracker':
        print('bench tracker: 1920 x 1080 rendered frames (noise 2 grey levels, blur 0.8 px, 20 % light gradient), '
              'one thread')
        print(f'{"N":>3} {"ours fps":>9} {"Hough fps":>10} {"speedup":>8} {"ours med px":>12} {"Hough med px":>13} '
              f'{"ours p95":>9} {"Hough p95":>10} {"ours mm":>8} {"id swaps":>9}')
        for r in res['rows']:
            o, h = r['ours'], r['hough']
            print(f'{r["n_markers"]:>3} {o["fps"]:>9.0f} {h["fps"]:>10.0f} {r["speedup_vs_hough"]:>7.1f}x '
                  f'{o["median_error_px"]:>12.3f} {h["median_error_px"]:>13.3f} {o["p95_error_px"]:>9.3f} '
                  f'{h["p95_error_px"]:>10.3f} {o["median_error_mm"]:>8.3f} {o["frames_with_id_swap"]:>4}/{h["frames_with_id_swap"]}')
        print(f'Hough baseline: cv2.HoughCircles in a +-{res["hough_parameters"]["roi_px"]} px ROI per marker, '
              f'param1 {res["hough_parameters"]["param1"]}, param2 {res["hough_parameters"]["param2"]}')
        print('targets: >= 200 fps on one core, >= 3x the Hough baseline, median error < 0.1 px and < 0.8 mm')
        sn = res['snapping_truss']
        a, b = sn['recentred'], sn['not_recentred']
        print(f'snapping truss filmed at {sn["fps_filmed"]:g} fps ({sn["frames"]} frames, markers moving up to '
              f'{sn["max_move_per_frame_mm"]:.0f} mm between frames): max error {a["max_error_mm"]:.2f} mm with the '
              f're-centring of far-off markers, {b["max_error_mm"]:.2f} mm without ({b["max_error_mm"] / a["max_error_mm"]:.1f}x); '
              f'median {a["median_error_mm"]:.3f} / {b["median_error_mm"]:.3f} mm; {a["fps"]:.0f} / {b["fps"]:.0f} fps')
        return
    if res['bench'] == 'recorder':
        w = res['writer_only']
        print(f'bench recorder: N = {res["n_vertices"]} realtime load = {res["load_1x_messages_per_s"]:.0f} msg/s '
              f'(encoders, angles, torques, state at 100 Hz; markers at 50 fps), {res["duration_s"]:g} s per step')
        print(f'MCAP writer alone (zstd, no DDS): {w["messages_per_s"]:.0f} msg/s, {w["mb_per_s"]:.1f} MB/s '
              f'= {w["messages_per_s"] / res["load_1x_messages_per_s"]:.0f}x the load')
        for qos, label in (('best_effort', 'best effort (the QoS a realtime run records with)'),
                           ('reliable', 'reliable (the QoS a lockstep run records with)')):
            sw = res[qos]
            print(f'{label}:')
            print(f'{"load":>6} {"target msg/s":>13} {"sent msg/s":>11} {"offered":>8} {"recorded":>9} {"gaps":>6} '
                  f'{"missing":>8} {"MB/s":>6} {"file/msg MB":>12}  held')
            for r in sw['dds']:
                if 'error' in r:
                    print(f'{r["scale"]:>5g}x  {r["error"]}')
                    continue
                held = 'yes' if r['held'] else ('NO (loss)' if not r['zero_loss'] else 'NO (not offered)')
                print(f'{r["scale"]:>5g}x {r["target_messages_per_s"]:>13.0f} {r["published_messages_per_s"]:>11.0f} '
                      f'{100 * r["offered_fraction"]:>7.0f}% {r["recorded"]:>9} {r["lost_sequence_gaps"]:>6} '
                      f'{r["missing"]:>8} {r["mb_per_s"]:>6.2f} {r["file_mb"]:>5.2f}/{r["message_mb"]:<6.2f}  {held}')
            print(f'  max load held (zero loss, >= {100 * res["min_offered_fraction"]:.0f}% of the target offered): '
                  f'{sw["max_zero_loss_scale"]:g}x ({sw["max_zero_loss_messages_per_s"]:.0f} msg/s); '
                  + (f'first miss at {sw["first_miss_scale"]:g}x' if sw['first_miss_scale'] is not None
                     else f'no miss up to {sw["dds"][-1]["scale"]:g}x, the largest step'))
        print('target: zero loss at 10x (realtime QoS)')
        return
    if res['bench'] == 'physics':
        print(f'bench physics ({res["scenario"]}, zero-order hold 10 ms, same rtol)')
        print(f'{"N":>4} {"sim s/wall s":>13} {"ticks/s":>9} {"Radau sim s/s":>14} {"speedup":>8} '
              f'{"max dtheta [rad]":>17} {"steps/tick":>10}')
        for r in res['rows']:
            print(f'{r["n_vertices"]:>4} {r["sim_s_per_wall_s"]:>13.3f} {r["ticks_per_s"]:>9.0f} '
                  f'{r["radau_sim_s_per_wall_s"]:>14.4f} {r["speedup_vs_radau"]:>7.1f}x '
                  f'{r["max_angle_diff_rad"]:>17.2e} {r["steps_per_tick"]:>10.1f}')
        print(f'engine backend {res["backend"]} (compiled kernels loaded in {res["kernel_load_s"]:.2f} s, '
              f'before timing)')
        c = res['controller']
        print(f'torques of N = {c["n_vertices"]} per tick: paper law {c["paper_law_us_per_tick"]:.1f} us, user '
              f'controller ({c["controller"].rpartition(".")[2]}) {c["user_law_us_per_tick"]:.1f} us '
              f'({c["ratio"]:.1f}x), beside the engine\'s tick {c["engine_us_per_tick"]:.0f} us')
        rows = {r['n_vertices']: r for r in res['rows']}
        ok12 = rows[12]['speedup_vs_radau'] >= 20
        ok22 = rows[22]['ticks_per_s'] >= 1000
        print(f'targets: >= 20x Radau at N = 12 ({"met" if ok12 else "NOT met"}); '
              f'>= 1000 ticks/s at N = 22, local ({"met" if ok22 else "NOT met"})')
        return
    print(f'bench dds ({res["scenario"]}, {res["duration_s"]:g} s of simulated time per run), lockstep '
          '(naive: a SingleThreadedExecutor in every process; ours: own wait sets):')
    print(f'{"N":>4} {"naive t/s":>10} {"ours t/s":>9} {"ours/naive":>11} {"x realtime":>11} {"+FIFO t/s":>10} '
          f'{"local t/s":>10} {"timeouts":>9} {"CPU ms/tick":>12} {"bridge":>7} {"per vertex":>11}')
    for r in res['lockstep']:
        fifo = f'{r["fifo_ticks_per_s"]:>10.0f}' if r['fifo_ticks_per_s'] is not None else f'{"refused":>10}'
        print(f'{r["n_vertices"]:>4} {r["naive_ticks_per_s"]:>10.0f} {r["lockstep_ticks_per_s"]:>9.0f} '
              f'{r["ratio_to_naive"] or 0:>10.2f}x {r["ratio_to_realtime"]:>10.2f}x {fifo} {r["local_physics_ticks_per_s"]:>10.0f} '
              f'{r["tick_timeouts"]!s:>9} {r["cpu_ms_per_tick"] or 0:>12.2f} {r["bridge_cpu_ms_per_tick"] or 0:>7.2f} '
              f'{r["vertex_cpu_ms_per_tick"] or 0:>11.3f}')
    print(f'(+FIFO: ours with every process at SCHED_FIFO priority {FIFO_PRIORITY}, run field rt_priority; CPU columns: ours)')
    rt = res['realtime']

    def rt_line(label, r):
        lat = r.get('latency_ms') or {}
        return (f'{label}: {r["ticks_per_s"]:.0f} ticks/s, latency median {lat.get("median", float("nan")):.2f} ms, '
                f'p99 {lat.get("p99", float("nan")):.2f} ms, max {lat.get("max", float("nan")):.2f} ms; '
                f'torques delivered {100 * (r.get("torques_delivered_fraction") or 0):.1f} %; overruns {r.get("overruns")}; '
                f'CPU share {100 * (r.get("cpu_share_of_2_cores") or 0):.0f} % of 2 cores')
    print(rt_line('realtime N = 22, naive', rt['naive']))
    print(rt_line('realtime N = 22, ours ', rt))
    if rt['fifo']['rt_priority']:
        print(rt_line('realtime N = 22, ours + SCHED_FIFO', rt['fifo']))
    else:
        print('realtime N = 22, ours + SCHED_FIFO: refused here (no CAP_SYS_NICE)')
    if res['search']['lockstep']:
        print(f'largest N holding each target (ours{" + SCHED_FIFO" if res["fifo_priority"] else ""}; '
              'searched from N = 4 up to the first miss):')
        print('  lockstep >= 200 ticks/s: ' + ', '.join(f'N={r["n_vertices"]} {r["ticks_per_s"]:.0f}' for r in res['search']['lockstep'])
              + f' -> largest N = {res["largest_n_lockstep_200"]}')
        print('  realtime: ' + ', '.join(
            f'N={r["n_vertices"]} {r["ticks_per_s"]:.0f} ticks/s, {100 * (r.get("torques_delivered_fraction") or 0):.0f} % delivered, '
            f'p99 {(r.get("latency_ms") or {}).get("p99", float("nan")):.1f} ms' for r in res['search']['realtime']))
        print(f'    holds 100 Hz (>= 95 ticks/s, >= 95 % delivered): largest N = {res["largest_n_realtime_100hz"]}; '
              f'and p99 < 5 ms: largest N = {res["largest_n_realtime_p99_5ms"]}')
    pp = res['profile']
    w = pp['wakeup_overshoot_ms']
    print(f'profile: this machine wakes a process sleeping 2 ms late by median {w["median"]:.2f} ms, p99 {w["p99"]:.2f} ms, '
          f'max {w["max"]:.2f} ms (idle; the floor under any realtime latency here)')
    if 'cpu_us_per_message' in pp:
        n12 = next((r for r in res['lockstep'] if r['n_vertices'] == 12), None)
        print(f'         one message between two processes (Fast DDS, reliable, raw CDR, own wait sets) costs '
              f'{pp["cpu_us_per_message"]:.0f} us of CPU (sender + receiver; round trip {pp["round_trip_us"]:.0f} us, '
              f'{pp["ping"]["voluntary_switches_per_round_trip"]:.1f} context switches per round trip per side); '
              f'publish + take inside one process: {pp["in_process_publish_take_us"]:.1f} us')
        if n12:
            msgs = 4 * 12 + 2
            print(f'  a lockstep tick at N = 12 moves {msgs} messages: {msgs * pp["cpu_us_per_message"] / 1e3:.1f} ms of '
                  f'CPU in DDS alone (measured in all: {n12["cpu_ms_per_tick"] or 0:.1f} ms), a ceiling of '
                  f'{2e6 / (msgs * pp["cpu_us_per_message"]):.0f} ticks/s on 2 cores')
    print('naive baseline reported in issue 7: 203 ticks/s (N=4), 66 ticks/s (N=12); realtime N=22 median 41 ms / p99 145 ms')
    print('targets: >= 600 ticks/s (N=4), >= 200 ticks/s (N=12), realtime N=22 p99 < 5 ms')


def main(args) -> int:
    if args.which == 'physics':
        res = bench_physics(args.quick)
    elif args.which == 'dds':
        res = bench_dds(args.quick)
    elif args.which == 'recorder':
        res = bench_recorder(args.quick)
    elif args.which == 'response':
        res = bench_response(args.quick)
    elif args.which == 'discovery':
        res = bench_discovery(args.quick)
    elif args.which == 'link':
        res = bench_link(args.quick)
    else:
        res = bench_tracker(args.quick)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        _print(res)
    return 0
