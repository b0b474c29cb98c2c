"""The distributed chain under change and failure, over real DDS: live ko changes, rogue torques,
a killed vertex (watchdog), a respawned vertex (rejoin)."""
from __future__ import annotations

import os
import re
import signal
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_no_leftovers, oddchain, wait_for
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds
from oddchain_nodes.launcher import PROBE_END_S, NodeSpec

pytestmark = pytest.mark.integration
LOCKSTEP_ANGLE_TOL = 1e-9        # rad, as for the plain lockstep test (issue 7)

KO_STEP = """
name: truss-ko-step
description: the truss with ko switched on at t = 1 s (one step of the paper's protocol)
parameters:
  n_vertices: 4
  material: silicone
  left_end: clamped
  right_end: clamped
  clamp_anchor: true
  strain: 0.04
  ko: 0.0
  rtol: 1.0e-4
  initial_kick: 1.0e-4
  duration: 2.0
  analysis: truss
schedule:
  - {t: 1.0, set: {ko: 6.0e-3}}
"""


def _local_and_lockstep(tmp_path, text: str):
    """The scenario ``text`` run locally and over DDS in lockstep; every scheduled push answered."""
    path = tmp_path / 'scenario.yaml'
    path.write_text(text)
    scn = load(str(path))
    local = run_local(scn)
    out = run_dds(scn, {}, clock='lockstep', say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['parameter_pushes'] == 4 and out['parameter_push_failures'] == 0
    return local, out


def test_scheduled_ko_change_reaches_every_vertex_and_lockstep_still_equals_local(tmp_path):
    local, out = _local_and_lockstep(tmp_path, KO_STEP)
    traj = np.load(out['trajectory_npz'])
    tq = traj['torques']
    assert not np.any(tq[:100]) and np.any(tq[100:])           # ko = 0 until t = 1 s, then on
    assert np.max(np.abs(traj['dtheta'] - np.array(local.recording.dtheta))) < LOCKSTEP_ANGLE_TOL
    assert_no_leftovers(out['pids'].values())


TAU_STEP = KO_STEP.replace('truss-ko-step', 'truss-tau-step').replace(
    'ko switched on at t = 1 s (one step of the paper\'s protocol)', 'its motors\' saturation raised at t = 1 s').replace(
    'ko: 0.0', 'ko: 0.05\n  tau_max: 0.002').replace('set: {ko: 6.0e-3}', 'set: {tau_max: 0.02}')


def test_scheduled_tau_max_raise_is_the_bound_of_the_vertices_and_of_the_bridge(tmp_path):
    """A scheduled tau_max above the scenario's: the vertices saturate at the new value and the bridge
    does not clamp them back to the old one (it did: its bound was the scenario's, fixed)."""
    local, out = _local_and_lockstep(tmp_path, TAU_STEP)
    assert out['dropped']['clamped'] == 0, out['dropped']
    tq = np.abs(np.load(out['trajectory_npz'])['torques'])
    assert np.max(tq[:100]) == pytest.approx(0.002) and np.max(tq[100:]) == pytest.approx(0.02)
    assert np.max(np.abs(tq - np.abs(np.array(local.recording.torques)))) < 1e-12
    assert_no_leftovers(out['pids'].values())


ROGUE = """
import math, time, rclpy
from oddchain_msgs.msg import TorqueCommand
from sim_bridge.topics import control_qos, torque_topic
rclpy.init()
node = rclpy.create_node('rogue')
pub = node.create_publisher(TorqueCommand, torque_topic(1), control_qos('lockstep'))
print('up', time.time(), flush=True)
sent = 0
try:
    while rclpy.ok():                 # until the stop's SIGINT shuts rclpy down
        if pub.get_subscription_count() >= 1:
            if not sent:
                print('matched the bridge', time.time(), flush=True)
            for v, tau in ((1, 1.0), (1, math.nan), (9, 1e-3)):
                pub.publish(TorqueCommand(vertex=v, torque=tau, tick=0))
            sent += 3
            if sent % 150 == 0:
                print('sent', sent, time.time(), flush=True)
        time.sleep(0.02)
except KeyboardInterrupt:
    pass
"""


def test_rogue_torques_are_clamped_or_dropped():
    """A node that is not vertex 1 publishes on its torque topic: too large, NaN, a wrong index.

    The bridge waits for its vertices before it ticks, not for the rogue, which starts with them. A
    run of 3 s (0.7-1.0 s of ticking here, the rogue up ~1 s before it) once ended in a make test
    (2026-12-24) before any of the rogue's torques had reached the bridge (all counts 0), so the run
    lasted 10 s (~1.8 s of ticking then); this machine ticks ~900/s (2026-12-25: 800 ticks in 0.9 s),
    so it lasts 30 s (~3-6 s of ticking). The rogue's log says when it found the bridge's reader."""
    scn = load('truss', {'duration': '30.0'})
    rogue = NodeSpec('/rogue', [sys.executable, '-c', ROGUE], required=False)
    out = run_dds(scn, {'duration': '30.0'}, clock='lockstep', extra_specs=[rogue], say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    d = out['dropped']
    logs = Path(out['log_dir'])
    assert d['clamped'] > 0 and d['non_finite'] > 0 and d['unknown_vertex'] > 0, \
        (d, (logs / 'rogue.log').read_text(), (logs / 'chain_bridge.log').read_text())
    tq = np.load(out['trajectory_npz'])['torques']
    assert np.all(np.isfinite(tq)) and np.max(np.abs(tq)) <= scn.chain.tau_max
    assert out['ticks'] == 3000
    assert_no_leftovers(out['pids'].values())


@pytest.fixture
def off_profile(monkeypatch):
    """``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, which these tests set so as to kill over UDP only: a vertex
    SIGKILLed in the middle of a shared-memory exchange can leave its neighbours' transport wedged (one
    fresh-clone CI run, 2026-12-14: vertices 0 and 2 went silent for good when vertex 1 was killed at
    tick 238, never even logging their neighbour timeout; Fast DDS issue 5469). It does not do that:
    under LOCALHOST discovery rmw_fastrtps adds an SHM transport of its own (measured 2026-12-22; pinned
    in test_dds_profile), so these runs still talk SHM. What it does do is keep our one-host profile
    out (:func:`dds_profile.single_host` is false: rmw's default SHM sizes, as in every passing run of
    these tests since 2026-12-14) and give the writers ``MULTIHOST_HEARTBEAT_S``, so that a sample lost
    around the kill is sent again within 0.1 s (with Fast DDS's 3 s a neighbour's angle once came
    1.5 s late, and a reading of the kill's tick 2.3 s late)."""
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')


def _kill_later(log_dir, delay: float, name: str, record: dict):
    """on_start hook: SIGKILL ``name`` ``delay`` s after the bridge's tick loop has started."""
    def on_start(launcher):
        def go():
            log = log_dir / 'chain_bridge.log'
            wait_for(lambda: log.is_file() and 'tick loop started' in log.read_text(), 60,
                     what='the bridge to start ticking')
            time.sleep(delay)
            pid = launcher.pids()[name]
            record['pid'] = pid
            os.kill(pid, signal.SIGKILL)
        threading.Thread(target=go, daemon=True).start()
    return on_start


def test_killed_vertex_triggers_the_watchdog_and_the_chain_keeps_integrating(tmp_path, off_profile):
    ov = {'duration': '4.0', 'keep_going': 'true'}
    scn = load('truss', ov)
    killed: dict = {}
    out = run_dds(scn, ov, clock='realtime', log_dir=tmp_path, on_start=_kill_later(tmp_path, 1.5, '/chain/v01', killed),
                  say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert any('exited /chain/v01' in e for e in out['launcher_events']), out['launcher_events']
    assert out['watchdog_events'] >= 1 and out['ticks'] == 400
    tq = np.load(out['trajectory_npz'])['torques']
    assert np.any(tq[:50, 1])                       # vertex 1 commanded before it was killed ...
    # ... and from some tick on its motor is off to the end. The kill comes 1.5 s of wall time
    # after the first tick; a loaded machine's realtime run can be ticks behind the wall clock
    # then, so the tick it died at is read from the torques, and must leave >= 1 s of the run.
    off = int(np.flatnonzero(tq[:, 1])[-1]) + 1
    assert off <= len(tq) - 100, off
    assert np.all(np.any(tq[off:, [0, 2, 3]], axis=0))       # the others go on commanding meanwhile
    assert_no_leftovers(list(out['pids'].values()) + [killed['pid']])


def test_a_dead_vertex_costs_a_lockstep_run_one_timeout_not_one_per_tick(tmp_path, off_profile):
    # keep_going, no respawn: after its death the bridge stops waiting for vertex 1 (tick_timeout) and
    # its neighbours for its angle (neighbor_timeout), once each. Waiting 0.5 s per tick, as the
    # neighbours once did, would make these 2000 ticks last 1000 s: past the launch's 150 s timeout.
    # 20 s simulated, ~4-9 s of ticking after the kill: a lost sample waits for the writer's heartbeat
    # to be repaired (Fast DDS's: every 3 s; here 0.1 s, off_profile), and an 8 s run once ended 2.3 s
    # after vertex 0's reading of the kill's tick was lost, vertex 0 still waiting for it (2026-12-22).
    ov = {'duration': '20.0', 'keep_going': 'true', 'tick_timeout': '1.0'}
    killed: dict = {}
    out = run_dds(load('truss', ov), ov, clock='lockstep', log_dir=tmp_path, timeout=150,
                  on_start=_kill_later(tmp_path, 0.5, '/chain/v01', killed), say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['ticks'] == 2000 and out['absent_vertices'] == [1], \
        {k: out.get(k) for k in ('ticks', 'tick_timeouts', 'absent_vertices')}
    # Vertex 1 costs exactly one tick timeout. Over UDP a sample lost on the loopback under load is
    # repaired by Fast DDS only at the writer's next heartbeat (up to 3 s), and the samples behind it on
    # that reliable writer wait with it: once in a make test (2026-12-21) vertex 3's angle to vertex 2 came 1.5 s late at the
    # tick vertex 1 died, and vertex 2 then cost a timeout of its own and rejoined at the next tick.
    # Such a vertex is not dead: every other timeout must be followed by its rejoining.
    bridge = (tmp_path / 'chain_bridge.log').read_text()
    late = re.findall(r'no torque from vertex (\d+) within', bridge)
    assert late.count('1') == 1 and out['tick_timeouts'] == len(late), (late, out['tick_timeouts'])
    for v in set(late) - {'1'}:
        assert re.search(rf'vertex {v} answers again at tick \d+: rejoined', bridge), bridge[-2000:]
    for nb in ('v00', 'v02'):
        text = (tmp_path / f'chain_{nb}.log').read_text()
        assert text.count('no angle from neighbour 1 within 0.5 s') == 1 and 'neighbour 1 answers again' not in text, \
            text[-2000:]
    tq = np.load(out['trajectory_npz'])['torques']
    off = int(np.flatnonzero(tq[:, 1])[-1]) + 1
    # Vertices 2 and 3 go on commanding; vertex 0, whose only neighbour is vertex 1, commands
    # ko (dtheta_1 - 0) = 0 once vertex 1 is taken for silent (the paper's rule for a missing neighbour).
    assert off < 700 and np.all(np.any(tq[off:, [2, 3]], axis=0)), off
    assert np.all(tq[-100:, 0] == 0), tq[-100:, 0]
    assert_no_leftovers(list(out['pids'].values()) + [killed['pid']])


def _used_zero_angle(tau, dtheta, own, missing, has_hinge, p):
    """For each tick: whether a vertex's torque ``tau`` was computed with the angle of vertex ``missing``
    taken as 0 (the paper's rule for a missing neighbour) rather than with its angle, and whether the
    tick tells the two apart. The torque law acts on the encoders' quantised angles and the trajectory
    holds the true ones: the two laws must differ by 10x more than that (~1e-5 N m in a truss run
    here) for a tick to count; where both saturate alike, or dtheta of ``missing`` is near 0, it does not.
    ``own``: the vertex; the law and its end rules are the local run's (``chain_torques`` over the
    chain's ``has_hinge``); ``p``: the run's parameters (ko, tau_max, digital_stiffness)."""
    from sim_bridge.torque_law import chain_torques

    def law(zero):
        th = dtheta.copy()
        if zero:
            th[:, missing] = 0.0
        return np.array([chain_torques(row, has_hinge, p['ko'], p['tau_max'], p['digital_stiffness'])[0][own]
                         for row in th])
    real, zero = law(False), law(True)
    return np.abs(tau - zero) < np.abs(tau - real), np.abs(real - zero) > 1e-4


def _log_spans(text, start, end, n):
    """Tick spans [a, b] from a log: ``start`` and ``end`` are regexes whose group 1 is a tick, paired
    in order (each end follows its start; a last start without an end runs to the last tick, ``n`` - 1)."""
    starts = [int(t) for t in re.findall(start, text)]
    ends = [int(t) for t in re.findall(end, text)]
    assert len(ends) <= len(starts), text
    return [(a, ends[i] if i < len(ends) else n - 1) for i, a in enumerate(starts)]


def test_respawned_vertex_rejoins_the_lockstep_run(tmp_path, off_profile):
    # tick_timeout above the vertices' neighbour timeout (0.5 s): the dead vertex's neighbours, which
    # wait that long for its angle, must not be declared absent with it.
    # 150 s: the kill comes 0.5 s of wall time after the first tick, which is 100-300 ticks at today's
    # lockstep speeds; the run must go on well past the rejoin. The new process takes seconds to
    # start and join, and meanwhile the run goes on at full speed (a dead vertex costs one timeout):
    # a 10 s run (1000 ticks) once ended before it was back, and a 40 s run (2026-12-22, make test) had
    # it back at tick 3005, 3.2 s after the timeout at 835 ticks/s, 5 ticks short of the 1000 to go
    # that the check below wants; a 60 s run (2026-12-25, make test, ~1000 ticks/s) had it back at tick
    # 5510 of 6000, 5.1 s after the timeout. So 150 s: 15000 ticks, ~15 s of wall time here.
    # No tick_resend within the timeout: a resent reading lets a process respawned in under a second
    # answer the very tick its predecessor died in (a fresh-clone CI run: no timeout at all). This test is
    # about rejoining after the bridge has given up on the dead vertex; the resend is tested on its own.
    ov = {'duration': '150.0', 'respawn': 'true', 'tick_timeout': '1.0', 'tick_resend': '100'}
    scn = load('truss', ov)
    killed: dict = {}
    out = run_dds(scn, ov, clock='lockstep', log_dir=tmp_path, on_start=_kill_later(tmp_path, 0.5, '/chain/v02', killed),
                  say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert any('respawned /chain/v02' in e for e in out['launcher_events']), out['launcher_events']
    assert out['tick_timeouts'] >= 1 and out['ticks'] == 15000
    tq = np.load(out['trajectory_npz'])['torques']
    # The new process commands vertex 2 again: the bridge waits for it once more (it is not absent at
    # the end) and its torques are back. (Not "every torque != 0": the law acts on quantised encoder
    # angles, so a torque crossing zero can be exactly 0; a fresh clone's run hit that.)
    assert 2 not in out['absent_vertices'], out['absent_vertices']
    # The longest run of zero torques is the time it was dead (its neighbours wait neighbor_timeout for
    # its angle once, then go on without it); it is back with at least 10 s of the run to go.
    edges = np.diff(np.r_[0, (tq[:, 2] == 0).astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    k = np.argmax(ends - starts)
    runs = list(zip(starts.tolist(), ends.tolist()))
    assert ends[k] - starts[k] >= 1 and ends[k] <= len(tq) - 1000, runs
    assert np.count_nonzero(tq[ends[k]:, 2]) >= 0.9 * (len(tq) - ends[k]), runs
    # The bridge gave up on it at the first of those ticks (tick T), and took it back.
    bridge_log = (tmp_path / 'chain_bridge.log').read_text()
    n = len(tq)

    def bridge_gave_up(v):
        return _log_spans(bridge_log, rf'tick (\d+): no torque from vertex {v} within',
                          rf'vertex {v} answers again at tick (\d+)', n)
    gave_up = bridge_gave_up(2)
    assert gave_up and starts[k] <= gave_up[0][0] < ends[k] and 'vertex 2 answers again' in bridge_log, (gave_up, runs)
    # Its neighbours computed with dtheta_2 = 0 exactly the ticks their logs name, from "tick t: no
    # angle from neighbour 2" to "neighbour 2 answers again (... used here from tick u on)", and with
    # its angle at every other tick. Which angle a neighbour used is read from its torques
    # (_used_zero_angle), at the ticks where the bridge applied them: not where it had given that
    # neighbour up too ("tick t: no torque from vertex j" to "vertex j answers again at tick u"). It
    # gives up the neighbours of a killed vertex where they are held up at the kill for about a second
    # (2 of 10 respawn runs here, 2026-12-24: vertices 1, 2 and 3 at the same tick; most likely in
    # sending to the dead process's SHM port, dds_profile.SHM_LOCK_TIMEOUT_S; not traced).
    # Which neighbours waited cannot be told from the bridge's side: both (the old process died before
    # it sent tick T's angle); one only (the new process sent its first angle to the other within that
    # one's 0.5 s wait); or neither (the old process died after it had sent T's angle and the new one
    # answered T + 1's reading in time: the bridge, having given the vertex up and not waiting for it,
    # took it back only at the first of its torques that came before the others': one, two and eight
    # zero torques in fresh-clone CI runs of 2026-12-17, -22 and -24, each with both neighbours' logs
    # empty). A joining process's first angles reached its neighbours ~50 ticks after their own tick
    # (5 of 6 runs here; most likely repaired after a heartbeat): so the log says from which tick on.
    from sim_bridge.physics import ChainEngine
    p = scn.all_parameters()
    dtheta = np.load(out['trajectory_npz'])['dtheta']
    has_hinge = ChainEngine(scn.chain).has_hinge
    for nb, own in (('v01', 1), ('v03', 3)):
        log = (tmp_path / f'chain_{nb}.log').read_text()
        used_zero, decided = _used_zero_angle(tq[:, own], dtheta, own, 2, has_hinge, p)
        for a, b in bridge_gave_up(own):
            decided[a:b + 1] = False
        expected = np.zeros(n, bool)
        for a, b in _log_spans(log, r'tick (\d+): no angle from neighbour 2 within',
                               r'neighbour 2 answers again \(its angle of tick \d+, used here from tick (\d+) on\)', n):
            expected[a:b] = True
            decided[b] = False       # that tick may have been computed before the angle came
        wrong = np.flatnonzero(decided & (used_zero != expected))
        assert wrong.size == 0, (nb, log, runs, wrong[:20].tolist())
    assert_no_leftovers(list(out['pids'].values()) + [killed['pid']])


CRASHY = """
import os, signal, sys, time
marker, crashes = sys.argv[1], int(sys.argv[2])
done = open(marker).read().count('x') if os.path.exists(marker) else 0
if done < crashes:                      # crash before rclpy, as Fast DDS's type-lookup thread did
    with open(marker, 'a') as fh:
        fh.write('x')
    os.kill(os.getpid(), signal.SIGSEGV)
import rclpy
rclpy.init()
node = rclpy.create_node('crashy')
try:
    while True:
        time.sleep(0.05)
except KeyboardInterrupt:
    pass
"""
BOSS = """
import time, rclpy
rclpy.init()
node = rclpy.create_node('boss')
time.sleep(4.0)
"""


@pytest.mark.parametrize('crashes, code', [(1, 0), (2, 3)])
def test_a_node_that_crashes_at_start_up_is_started_once_more(tmp_path, crashes, code):
    from oddchain_nodes.launcher import Launcher
    specs = [NodeSpec('/crashy', [sys.executable, '-c', CRASHY, str(tmp_path / 'marker'), str(crashes)]),
             NodeSpec('/boss', [sys.executable, '-c', BOSS], main=True)]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)
    assert launcher.run(timeout=60) == code
    assert launcher.events[0] == 'restarted /crashy at start-up (signal SIGSEGV)', launcher.events
    assert (tmp_path / 'marker').read_text() == 'x' * crashes
    if code:                              # the second crash stops the launch and names the node
        assert launcher.failed_node == '/crashy'
    assert_no_leftovers(launcher.pids().values())


STUBBORN = """
import signal, time, rclpy
rclpy.init()
node = rclpy.create_node('stubborn')
for sig in (signal.SIGINT, signal.SIGTERM):     # a node whose teardown never ends (one held up by a dead port)
    signal.signal(sig, signal.SIG_IGN)
while True:
    time.sleep(0.05)
"""


def test_a_launch_whose_node_died_kills_the_rest_after_1_s(tmp_path):
    """A node of the launch dies: the launcher exits 3 within 2 s and names it (issue 2), also when
    another node does not end after its SIGINT. That one gets SIGKILL after FAILED_STOP_GRACE_S
    (1 s), not the 3 s grace and the SIGTERM of a stop the user asked for: a CI run (2026-12-24)
    failed when a node held up by the killed vertex's SHM port took 2.95 s."""
    from oddchain_nodes.launcher import Launcher
    specs = [NodeSpec('/stubborn', [sys.executable, '-c', STUBBORN]),
             NodeSpec('/victim', [sys.executable, '-c', STUBBORN.replace("'stubborn'", "'victim'")])]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)
    killed = {}

    def kill_the_victim(launcher):
        time.sleep(0.5)                 # the stubborn node has its signals ignored by now
        killed['t'] = time.monotonic()
        os.kill(launcher.pids()['/victim'], signal.SIGKILL)
    assert launcher.run(on_ready=kill_the_victim, timeout=60) == 3
    elapsed = time.monotonic() - killed['t']
    assert launcher.failed_node == '/victim'
    assert launcher.events == ['SIGKILL to /stubborn: still running 1.0 s after SIGINT'], launcher.events
    assert elapsed < 2.0, elapsed
    assert_no_leftovers(launcher.pids().values())


BOSS_AFTER = """
import os, sys, time, rclpy
rclpy.init()
node = rclpy.create_node('boss')
while not all(os.path.exists(p) for p in sys.argv[1:]):     # the others are ready for their stop
    time.sleep(0.02)
"""


SLOW_TO_END = """
import signal, sys, time, rclpy
rclpy.init()
node = rclpy.create_node(sys.argv[1])
signal.signal(signal.SIGTERM, signal.default_int_handler)  # the first signal of a stop before ready
open(sys.argv[2] + '.up', 'w').close()                     # its signals are set: the boss may end
try:
    while True:
        time.sleep(0.02)
except KeyboardInterrupt:
    open(sys.argv[2], 'w').write(repr(time.time()))      # when its signal came
    time.sleep(0.5)                                        # a teardown that takes a while
"""


def test_a_stop_signals_each_stage_once_the_one_before_has_ended(tmp_path):
    """NodeSpec.stop_stage: at the end of a launch the nodes of stage 1 (the tracker, the recorder
    at 2) get their signal only once those of stage 0 have ended, so that they still read what the
    others publish until then. The main node's clean exit ends the launch, as the bridge's does
    (also when it comes before the launcher has seen the whole graph: a short run)."""
    from oddchain_nodes.launcher import Launcher

    def node(name, stage):
        return NodeSpec(f'/{name}', [sys.executable, '-c', SLOW_TO_END, name, str(tmp_path / name)], stop_stage=stage)
    specs = [node('reader', 1), node('writer', 0), node('last', 2),
             NodeSpec('/boss', [sys.executable, '-c', BOSS_AFTER,
                                *(str(tmp_path / f'{n}.up') for n in ('reader', 'writer', 'last'))], main=True)]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)
    assert launcher.run(timeout=60) == 0 and launcher.events == [], launcher.events
    t = {n: float((tmp_path / n).read_text()) for n in ('writer', 'reader', 'last')}
    assert t['reader'] - t['writer'] >= 0.5, t          # after the writer's 0.5 s teardown, not with it
    assert t['last'] - t['reader'] >= 0.5, t
    assert_no_leftovers(launcher.pids().values())


STUCK = """
import signal, sys, time, rclpy
from oddchain_nodes.launcher import stacks_on_signal
if sys.argv[1] == 'ours':
    stacks_on_signal()
rclpy.init()
node = rclpy.create_node(sys.argv[2])
signal.signal(signal.SIGINT, signal.SIG_IGN)      # its stop never ends (rclpy takes SIGTERM: SIGKILL ends it)
open(sys.argv[3], 'w').close()                    # its signals are set: the boss may end


def held_up_in_its_stop():
    while True:
        time.sleep(0.05)


held_up_in_its_stop()
"""


def test_a_node_still_running_a_grace_after_the_stop_writes_its_stacks_to_its_log_before_its_sigterm(tmp_path):
    """A node that takes launcher.STACKS_SIGNAL (launcher.stacks_on_signal: every node of ours and the
    recorder) and is still running STOP_GRACE_S after the SIGINT of a stop gets that signal before its
    SIGTERM, and its log shows where it was. A process without the handler gets none (the signal's
    default action would kill it), only the SIGTERM."""
    from oddchain_nodes.launcher import Launcher
    ready, up = tmp_path / 'ready', [str(tmp_path / 'stuck.up'), str(tmp_path / 'plain.up')]
    specs = [NodeSpec('/stuck', [sys.executable, '-c', STUCK, 'ours', 'stuck', up[0]]),
             NodeSpec('/plain', [sys.executable, '-c', STUCK, 'plain', 'plain', up[1]]),
             NodeSpec('/boss', [sys.executable, '-c', BOSS_AFTER, str(ready), *up], main=True)]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)
    assert launcher.run(timeout=60, on_ready=lambda _l: ready.touch()) == 0
    assert launcher.ready_time is not None          # a stop after the graph was complete: SIGINT first
    ev = [re.sub(r'running [0-9.]+ s', 'running T s', e) for e in launcher.events]
    assert ev == ["SIGUSR1 to /stuck: its threads' stacks are in its log",
                  'SIGTERM to /stuck: still running T s after SIGINT', 'SIGTERM to /plain: still running T s after SIGINT',
                  'SIGKILL to /stuck: still running T s after SIGINT', 'SIGKILL to /plain: still running T s after SIGINT'], \
        launcher.events
    log = (tmp_path / 'logs' / 'stuck.log').read_text()
    assert 'most recent call first' in log and 'in held_up_in_its_stop' in log, log
    assert 'held_up_in_its_stop' not in (tmp_path / 'logs' / 'plain.log').read_text()
    assert_no_leftovers(launcher.pids().values())


def test_a_run_whose_bridge_is_stuck_is_stopped_after_its_stall_timeout_with_every_nodes_stacks(tmp_path):
    """A bridge that stops ticking (here SIGSTOPped after its tenth tick, as one deadlocked in native
    code would stand) used to keep ``run_dds`` (and ``oddchain run``) waiting for ever. Now the run is
    stuck once its tick has stood still ``stall_timeout`` s beyond its ``tick_timeout``: every node
    still running writes its stacks to its log, the run stops and says where it stood."""
    stall, tick_wait = 3.0, 1.0
    ov = {'duration': '600', 'tick_timeout': str(tick_wait)}
    pids, stopped = {}, []

    def on_tick(done: int, _total: int) -> None:
        if done >= 10 and not stopped:
            os.kill(pids['/chain/bridge'], signal.SIGSTOP)
            stopped.append((done, time.monotonic()))
    out = run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, work_dir=tmp_path / 'run',
                  on_start=lambda launcher: pids.update(launcher.pids()), progress=on_tick, stall_timeout=stall)
    took = time.monotonic() - stopped[0][1]
    assert out['launcher_exit_code'] == 5 and out['failed_node'] == '/chain/bridge', out.get('error')
    assert re.fullmatch(r"the bridge's tick has stood at (\d+) of 60000 for 4 s", out['stalled']), out['stalled']
    assert int(re.search(r'at (\d+)', out['stalled']).group(1)) >= stopped[0][0]
    assert out['error'].startswith('the run is stuck: ') and out['log_dir'] in out['error']
    assert '(stall_timeout 3 s + tick_timeout 1 s)' in out['error'], out['error']
    assert stall + tick_wait <= took < stall + tick_wait + 15, took      # judged then, and the failed launch's short stop
    asked = sorted(e.split(':')[0] for e in out['launcher_events'] if e.startswith('SIGUSR1 to '))
    assert asked == ['SIGUSR1 to /chain/bridge'] + [f'SIGUSR1 to /chain/v{i:02d}' for i in range(4)], \
        out['launcher_events']
    log = Path(out['log_dir']) / 'chain_v01.log'     # a vertex, still running, waiting for the next reading
    assert 'most recent call first' in log.read_text(errors='replace'), log
    assert_no_leftovers(pids.values())


def test_a_graph_probe_that_does_not_end_with_the_launch_is_killed_and_the_run_is_kept(tmp_path):
    """The launcher sees the graph through a probe process (``graph_probe.py``: a launcher that made
    and destroyed a DDS participant of its own once hung for good in the destruction), which it ends
    with the run's nodes. One that does not end (here SIGSTOPped once the graph was complete, as one
    deadlocked in its participant's destruction would stand) is killed 1 s after its SIGTERM, said in
    the events; the run is as it was."""
    ov = {'duration': '60'}
    probe = []

    def stop_the_probe(launcher) -> None:
        probe.append(launcher.probe_pid)
        os.kill(probe[0], signal.SIGSTOP)
    out = run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, work_dir=tmp_path / 'run',
                  on_ready=stop_the_probe)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['ticks'] == 6000 and probe and probe[0] not in out['pids'].values()
    killed = [e for e in out['launcher_events'] if e.startswith('SIGKILL to the graph probe: ')]
    m = re.fullmatch(r'SIGKILL to the graph probe: still running (\d+\.\d) s after its SIGTERM', killed[0]) \
        if len(killed) == 1 else None
    # Killed once its PROBE_END_S is over, and not before. The probe is reaped after the run's nodes
    # have ended, so the figure is the longer of the two: 1.x s here, 2.2 s in a fresh-clone CI
    # (2026-12-25) whose nodes took that long to stop. How long a stop takes is not this test's to bound.
    assert m and float(m.group(1)) >= PROBE_END_S, out['launcher_events']
    assert_no_leftovers([probe[0], *out['pids'].values()])


def test_a_stall_timeout_that_cannot_be_kept_is_refused_before_anything_starts():
    for args, says in ((['--stall-timeout', '-1'], '--stall-timeout = -1.0 is not allowed: >= 0 [s] (0: no limit)'),
                       (['--stall-timeout', '5', '--transport', 'local'],
                        '--stall-timeout = 5.0 is not allowed with --transport local')):
        r = oddchain('run', 'truss', *args, timeout=120)
        assert r.returncode == 1 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)


def test_a_launch_stopped_while_it_waits_for_the_graph_stops_at_once(tmp_path):
    """SIGINT while a node is not on the graph yet: the launcher stops then, not after its 60 s
    graph timeout (it used to look at the signal only once every node was up)."""
    from oddchain_nodes.launcher import Launcher
    specs = [NodeSpec('/never_joins', [sys.executable, '-c', 'import time; time.sleep(60)'])]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    try:
        rc = launcher.run(timeout=120)
    finally:
        timer.cancel()
    assert rc == 128 + signal.SIGINT and launcher.interrupted_by == 'SIGINT'
    assert launcher.ready_time is None
    assert time.monotonic() - t0 < 30, 'waited for the graph timeout'
    assert_no_leftovers(launcher.pids().values())


NEVER_JOINS = """
import signal, sys, time
from oddchain_nodes.launcher import stacks_on_signal
stacks_on_signal()
signal.signal(signal.SIGTERM, signal.SIG_IGN)     # stuck in its start: only SIGKILL ends it
open(sys.argv[1], 'w').close()


def stuck_in_its_start():
    while True:
        time.sleep(0.05)


stuck_in_its_start()
"""


def test_a_node_stuck_in_its_start_writes_its_stacks_before_the_sigkill_of_a_start_up_stop(tmp_path):
    """A launch stopped during start-up signals SIGTERM first; a node still running a grace later
    used to get a second SIGTERM and a SIGKILL, and nothing said where it was stuck. Now it gets
    STACKS_SIGNAL before that SIGTERM, as in a stop after start-up."""
    from oddchain_nodes.launcher import Launcher
    up = tmp_path / 'up'
    specs = [NodeSpec('/never', [sys.executable, '-c', NEVER_JOINS, str(up)])]
    launcher = Launcher(specs, tmp_path / 'logs', say=lambda s: None)

    def interrupt_once_up():
        wait_for(up.exists, 60, what='the node\'s signals set')
        os.kill(os.getpid(), signal.SIGINT)
    rc = launcher.run(timeout=120, on_start=lambda _l: threading.Thread(target=interrupt_once_up, daemon=True).start())
    assert rc == 128 + signal.SIGINT and launcher.ready_time is None
    ev = [re.sub(r'running [0-9.]+ s', 'running T s', e) for e in launcher.events]
    assert ev == ["SIGUSR1 to /never: its threads' stacks are in its log",
                  'SIGTERM to /never: still running T s after SIGTERM',
                  'SIGKILL to /never: still running T s after SIGTERM'], launcher.events
    log = (tmp_path / 'logs' / 'never.log').read_text()
    assert 'most recent call first' in log and 'in stuck_in_its_start' in log, log
    assert_no_leftovers(launcher.pids().values())


def test_a_run_stopped_by_a_signal_raises_interrupted_so_that_a_benchmark_stops_too():
    """run_dds takes the signal (its launcher does) and stops the nodes. A caller doing many runs (a
    benchmark) used to get a summary back and go on with the next run; now it gets Interrupted, unless
    it asks for the summary (oddchain run and sweep do)."""
    from oddchain_nodes.launcher import Interrupted
    pids = {}
    ov = {'duration': '600'}
    timer = threading.Timer(3.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(Interrupted) as exc:
            run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, keep_files=False,
                    on_start=lambda launcher: pids.update(launcher.pids()))
    finally:
        timer.cancel()
    assert exc.value.signal_name == 'SIGINT' and time.monotonic() - t0 < 60
    assert len(pids) == 5
    assert_no_leftovers(pids.values())


def test_a_run_stopped_during_start_up_leaves_no_traceback_in_the_node_logs(tmp_path):
    """Stopped while its nodes import (0.3 s after they start): the launcher sends SIGTERM first during
    start-up, which ends an importing process quietly. With SIGINT every node's log ended in a
    KeyboardInterrupt traceback."""
    from oddchain_nodes.launcher import Interrupted
    timer = []

    def on_start(launcher):
        pids.update(launcher.pids())
        timer.append(threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)))
        timer[0].start()
    ov = {'duration': '600'}
    pids = {}
    try:
        with pytest.raises(Interrupted):
            run_dds(load('truss', ov), ov, say=lambda s: None, work_dir=tmp_path / 'run', on_start=on_start)
    finally:
        for t in timer:
            t.cancel()
    logs = sorted((tmp_path / 'run' / 'logs').glob('*.log'))
    assert len(logs) == 5
    tracebacks = {p.name: p.read_text().strip().splitlines()[-1] for p in logs if 'Traceback' in p.read_text()}
    assert not tracebacks, tracebacks
    assert_no_leftovers(pids.values())


def test_a_node_whose_context_a_signal_shut_down_ends_quietly():
    """A signal can shut rclpy's context down while a node is still being built: creating its next
    publisher raises (here rclpy's InvalidHandle; publishing raises RCLError "context is invalid"). That is
    the signal's consequence: one line that names the error, exit 0, no traceback. The same error with the context up is a fault and keeps its traceback."""
    import subprocess
    code = textwrap.dedent("""
        import sys
        import rclpy
        from std_msgs.msg import Empty
        from oddchain_nodes.node_main import run_node

        def factory():
            node = rclpy.create_node('builds')
            if sys.argv[1] == 'signal':
                rclpy.shutdown()                      # what rclpy's SIGTERM handler does
                node.create_publisher(Empty, 'x', 1)
            raise RuntimeError('a real fault')
        run_node(factory)
    """)
    quiet = subprocess.run([sys.executable, '-c', code, 'signal'], capture_output=True, text=True, timeout=60)
    assert quiet.returncode == 0 and 'Traceback' not in quiet.stderr, quiet.stderr
    assert re.search(r'stopped \(context shut down by a signal\): InvalidHandle: \S', quiet.stderr), quiet.stderr
    fault = subprocess.run([sys.executable, '-c', code, 'fault'], capture_output=True, text=True, timeout=60)
    assert fault.returncode == 1 and 'RuntimeError: a real fault' in fault.stderr, fault.stderr
