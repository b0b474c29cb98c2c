"""Integration tests over real DDS: real processes started by the launcher, real messages."""
from __future__ import annotations

import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers, children, oddchain, reap, wait_for
from native_stacks import command_line
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds

pytestmark = pytest.mark.integration
LOCKSTEP_ANGLE_TOL = 1e-9        # rad, issue 7: lockstep DDS == local after 1000 ticks


def test_lockstep_dds_reproduces_local_run_and_state_messages_carry_the_chain():
    """Bridge + 4 vertex processes exchange oddchain_msgs; the test listens to /chain/state too."""
    import rclpy
    from rclpy.context import Context
    from oddchain_msgs.msg import ChainState
    from sim_bridge.topics import STATE_TOPIC, state_qos

    overrides = {'duration': '10.0'}           # 1000 ticks at 100 Hz
    scn = load('truss', overrides)
    local = run_local(scn)

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('test_listener', context=ctx)
    got: list = []
    node.create_subscription(ChainState, STATE_TOPIC, lambda m: got.append(m), state_qos())
    stop = threading.Event()
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spinner = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        out = run_dds(scn, overrides, clock='lockstep', say=lambda s: None, state_listeners=1)
        wait_for(lambda: len(got) >= 100, 10, what='state messages')
    finally:
        stop.set()
        spinner.join()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert out['launcher_exit_code'] == 0, out
    assert out['ticks'] == 1000 and out['tick_timeouts'] == 0 and out['processes'] == 5
    traj = np.load(out['trajectory_npz'])
    diff = np.max(np.abs(traj['dtheta'] - np.array(local.recording.dtheta)))
    assert diff < LOCKSTEP_ANGLE_TOL, diff
    assert out['snapping'] == local.summary['snapping']
    m = got[-1]
    assert len(m.x) == len(m.angles) == 4 and all(np.isfinite(m.x))
    assert 0 < m.tick <= 1000 and m.sim_time == pytest.approx(m.tick * 0.01)
    assert_no_leftovers(out['pids'].values())


def test_lockstep_resending_the_readings_at_every_tick_still_equals_the_local_run(tmp_path):
    # tick_resend = 1 ms (the smallest allowed): a tick takes about that long, so the readings of many
    # ticks go out again before all torques are in, every vertex answers repeated readings and gets
    # repeated angles, and resent torques arrive after their tick (repeated). Nothing may change: the
    # same torques, no timeouts, no neighbour taken for silent. How many ticks go out again depends on
    # the machine's speed: 83 of 300 in a fresh-clone CI run of 2026-12-14, 11 and 24 of 300 on the
    # faster machine of 2026-12-17, 25 of 1000 on the machine of 2026-12-24 (a make test of 774 s),
    # hence 2000 ticks.
    overrides = {'duration': '20.0', 'tick_resend': '0.001'}
    scn = load('truss', overrides)
    local = run_local(scn)
    shown = []
    out = run_dds(scn, overrides, clock='lockstep', log_dir=tmp_path, say=lambda s: None,
                  progress=lambda done, total: shown.append((done, total)))
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    # The bar of `oddchain run` over DDS: the bridge's tick as it went, up to the last (sim_bridge/progress.py).
    assert len(shown) >= 2 and shown[-1] == (2000, 2000) and shown == sorted(set(shown)), shown
    assert out['ticks'] == 2000 and out['tick_timeouts'] == 0 and out['tick_resends'] >= 30, \
        {k: out.get(k) for k in ('ticks', 'tick_timeouts', 'tick_resends', 'dropped')}
    # A vertex answers a resent reading before the next tick's, on the same writer, so its repeat reaches
    # the bridge before the tick after: counted as repeated (159-401 here), never as stale.
    assert out['dropped']['stale'] == 0, out['dropped']
    # The first resends are in the bridge's log, with their tick and who had not answered; the rest counted.
    from sim_bridge.bridge_node import RESENDS_LOGGED
    said = re.findall(r'tick (\d+): readings sent again, (\d\.\d{3}) s without the torque of vertex ([\d, ]+)(;.*)?$',
                      (tmp_path / 'chain_bridge.log').read_text(), re.M)
    assert len(said) == RESENDS_LOGGED and [m[3] for m in said] == [''] * (RESENDS_LOGGED - 1) + ['; further resends are counted only'], said
    assert all(float(m[1]) >= 0.001 for m in said), said
    diff = np.max(np.abs(np.load(out['trajectory_npz'])['dtheta'] - np.array(local.recording.dtheta)))
    assert diff < LOCKSTEP_ANGLE_TOL, diff
    for log in tmp_path.glob('chain_v*.log'):
        assert 'no angle from neighbour' not in log.read_text(), log.read_text()[-2000:]
    assert_no_leftovers(out['pids'].values())


def _fifo_allowed() -> bool:
    probe = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))'
    return subprocess.run([sys.executable, '-c', probe], capture_output=True).returncode == 0


def test_rt_priority_runs_every_node_at_sched_fifo_and_lockstep_still_equals_local():
    if not _fifo_allowed():
        pytest.skip('SCHED_FIFO needs CAP_SYS_NICE, which this machine does not give')
    overrides = {'duration': '10.0', 'rt_priority': '10'}
    scn = load('truss', overrides)
    local = run_local(scn)
    seen: dict = {}

    def on_start(launcher):
        def look():                 # once ticking, every process is in its loop
            log = launcher.log_dir / 'chain_bridge.log'
            wait_for(lambda: log.is_file() and 'tick loop started' in log.read_text(), 60, what='the first tick')
            for name, pid in launcher.pids().items():
                try:
                    seen[name] = os.sched_getscheduler(pid) == os.SCHED_FIFO and os.sched_getparam(pid).sched_priority
                except OSError:
                    pass
        threading.Thread(target=look, daemon=True).start()
    out = run_dds(scn, overrides, clock='lockstep', say=lambda s: None, on_start=on_start)
    assert out['launcher_exit_code'] == 0 and out['rt_priority'] == 10, out.get('error')
    assert len(seen) == 5 and all(p == 10 for p in seen.values()), seen
    diff = np.max(np.abs(np.load(out['trajectory_npz'])['dtheta'] - np.array(local.recording.dtheta)))
    assert diff < LOCKSTEP_ANGLE_TOL, diff
    assert_no_leftovers(out['pids'].values())


def test_killing_a_vertex_stops_the_launch_within_2s_and_names_it():
    scn = load('truss', {'duration': '600'})
    killed = {}

    def kill_one(launcher):
        wait_for(lambda: True, 0.1)
        pid = launcher.pids()['/chain/v02']
        killed['t'] = time.monotonic()
        killed['pid'] = pid
        os.kill(pid, signal.SIGKILL)

    messages: list[str] = []
    out = run_dds(scn, {'duration': '600'}, on_ready=kill_one, say=messages.append)
    elapsed = time.monotonic() - killed['t']
    assert out['launcher_exit_code'] != 0
    assert out['failed_node'] == '/chain/v02'
    assert any('/chain/v02' in m and 'SIGKILL' in m for m in messages), messages
    assert elapsed < 2.0, elapsed
    assert_no_leftovers(out['pids'].values())


def test_cli_run_over_dds_prints_json_and_leaves_nothing():
    r = oddchain('run', 'truss', '--duration', '2', '--json', timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ('snapping', 'snap_frequency_hz', 'omega_gamma_over_b', 'theta_s_peak_to_peak_rad', 'ko_over_b',
                'sim_time_s', 'wall_time_s', 'processes', 'ticks', 'tick_timeouts', 'watchdog_events'):
        assert key in out, key
    assert out['processes'] == 5 and out['ticks'] == 200


def _sniff_rtps(stop: threading.Event, found: list) -> None:
    """Watch every non-loopback interface (AF_PACKET, both directions) for RTPS packets."""
    ETH_P_ALL = 0x0003
    s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(ETH_P_ALL))
    s.settimeout(0.1)
    while not stop.is_set():
        try:
            data, addr = s.recvfrom(65535)
        except socket.timeout:
            continue
        ifname = addr[0]
        if ifname == 'lo' or len(data) < 14 + 20 + 8 + 4:
            continue
        if struct.unpack('!H', data[12:14])[0] != 0x0800:     # IPv4 (Fast DDS here: UDPv4 + SHM)
            continue
        ihl = (data[14] & 0x0F) * 4
        if data[23] != 17:                                     # UDP
            continue
        payload = data[14 + ihl + 8:]
        if payload[:4] == b'RTPS':
            found.append((ifname, data[26:30], data[30:34]))
    s.close()


@pytest.mark.skipif(os.geteuid() != 0, reason='sniffing needs root (AF_PACKET)')
def test_no_dds_traffic_leaves_loopback():
    stop = threading.Event()
    found: list = []
    t = threading.Thread(target=_sniff_rtps, args=(stop, found))
    t.start()
    try:
        r = oddchain('run', 'truss', '--duration', '1', '--json', timeout=120)
        assert r.returncode == 0, r.stderr
    finally:
        stop.set()
        t.join()
    assert not found, f'RTPS packets on non-loopback interfaces: {found[:5]}'


def test_a_run_without_keep_files_removes_its_work_dir_but_a_failed_run_keeps_its_logs():
    import tempfile
    from pathlib import Path

    from oddchain_nodes.launcher import NodeSpec

    def run_dirs() -> set:
        return set(Path(tempfile.gettempdir()).glob('oddchain-run-*'))

    before = run_dirs()
    ov = {'duration': '1.0'}
    out = run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, keep_files=False)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['ticks'] == 100
    assert 'trajectory_npz' not in out and 'work_dir' not in out and 'log_dir' not in out
    assert run_dirs() == before
    assert_no_leftovers(out['pids'].values())

    broken = NodeSpec('/broken', [sys.executable, '-c', 'import sys; sys.exit(2)'])   # a required node that fails
    out = run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, keep_files=False, extra_specs=[broken])
    assert out['launcher_exit_code'] != 0 and out['failed_node'] == '/broken', out
    kept = run_dirs() - before
    assert kept == {Path(out['work_dir'])}
    assert (Path(out['log_dir']) / 'broken.log').is_file(), sorted(Path(out['log_dir']).iterdir())
    assert_no_leftovers(out['pids'].values())


def test_a_run_stopped_with_ctrl_c_keeps_its_ticks_and_exits_130(tmp_path):
    """`oddchain run` over DDS, SIGINT once its tick loop runs: exit 130 (the shell's convention),
    the summary of the ticks done so far, marked interrupted, and no process left."""
    work = tmp_path / 'work'
    p = subprocess.Popen([str(ROOT / 'oddchain'), 'run', 'truss', '--duration', '600', '--json',
                          '--work-dir', str(work)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = work / 'logs' / 'chain_bridge.log'
        # Once tick 0 is done (on a loaded machine it took over 1 s after the loop started, 2026-12-14).
        wait_for(lambda: log.is_file() and 'first tick done' in log.read_text(), 120, what='the first tick')
        time.sleep(0.5)
        nodes = children(p.pid)                        # the bridge, four vertices and the graph probe
        run_nodes = [k for k in nodes if 'oddchain_nodes.graph_probe' not in command_line(k)]
        assert len(run_nodes) == 5 and len(nodes) == 6, [command_line(k) for k in nodes]
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        reap(p)
    assert p.returncode == 130, err
    s = json.loads(out)
    assert s['interrupted'] == 'SIGINT' and 'of 60000 ticks' in s['error'], s.get('error')
    assert 0 < s['ticks'] < 60000 and 0 < s['sim_time_s'] < 600
    assert 'snapping' in s                              # the part that ran is analysed
    assert_no_leftovers(nodes)


STOPPED_LISTENER = """
import sys, rclpy
from oddchain_msgs.msg import ChainState
from sim_bridge.topics import STATE_TOPIC, state_qos
rclpy.init()
node = rclpy.create_node('stopped_listener')
last = [-1]


def got(m):
    if last[0] < 0 and len(sys.argv) > 2:       # the first state: say so (a file named by argv[2])
        open(sys.argv[2], 'w').write(str(m.tick))
    last[0] = max(last[0], m.tick)
node.create_subscription(ChainState, STATE_TOPIC, got, state_qos())
if len(sys.argv) > 3:                           # its subscription is made (a file named by argv[3])
    open(sys.argv[3], 'w').close()
try:
    rclpy.spin(node)
except BaseException:
    pass
finally:
    open(sys.argv[1], 'w').write(str(last[0]))
"""


def test_a_subscriber_a_moment_behind_still_gets_the_last_state(tmp_path):
    """The bridge waits, after its last tick, until its last reliable samples are acknowledged: a
    writer's samples die with its process. A state subscriber stopped (SIGSTOP) through the end of
    the run and let go on 1 s later still gets the final state. The old bridge exited at once, and a
    recorder a moment behind missed the last state (a loaded machine, about 1 run in 20)."""
    from oddchain_nodes.launcher import NodeSpec
    marker, logs = tmp_path / 'last_tick', tmp_path / 'logs'
    listener = NodeSpec('/stopped_listener', [sys.executable, '-c', STOPPED_LISTENER, str(marker)])
    bridge_log = logs / 'chain_bridge.log'

    def says(text):
        return lambda: bridge_log.is_file() and text in bridge_log.read_text()

    def hold_the_listener(launcher):
        pid = launcher.pids()['/stopped_listener']
        wait_for(says('tick loop started'), 120, what='the tick loop')
        os.kill(pid, signal.SIGSTOP)
        try:
            wait_for(says('tick loop ended'), 120, what='the last tick')
            time.sleep(1.0)                          # the bridge is at its end now, the listener still stopped
        finally:
            os.kill(pid, signal.SIGCONT)
    ov = {'duration': '2'}
    out = run_dds(load('truss', ov), ov, clock='lockstep', say=lambda s: None, state_listeners=1,
                  extra_specs=[listener], on_start=hold_the_listener, log_dir=logs)
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert 'unacknowledged_topics' not in out, out['unacknowledged_topics']
    assert int(marker.read_text()) == out['ticks'] == 200
    assert_no_leftovers(out['pids'].values())


def test_a_run_stopped_while_its_bridge_waits_for_acknowledgements_keeps_every_tick(tmp_path):
    """Ctrl-C as a run ends, while its bridge waits for a stopped subscriber to acknowledge the last
    state: the run's result is there, with every tick. The bridge writes it before that wait
    (``bridge_node.end_run``). It used to write it after, and the wait (up to 5 s) went on through the
    SIGINT: the launcher killed the bridge 2 s after the SIGINT with nothing written (this test, before
    the change). A Ctrl-C test lost its result that way in a `make test` of 2026-12-24, its bridge
    waiting for readers that were stopping too."""
    work, first, up = tmp_path / 'work', tmp_path / 'first_state', tmp_path / 'listening'
    listener = subprocess.Popen([sys.executable, '-c', STOPPED_LISTENER, str(tmp_path / 'last_tick'), str(first), str(up)])
    run = None
    try:
        # The listener's subscription is there before the run starts: a CI run (2026-12-25) started
        # both at once and its 8 s truss ticked in 0.9 s, over before the listener had matched it.
        # A truss of 20 s takes 2-10 s of ticking here, after a start-up of a few seconds.
        wait_for(up.is_file, 120, what="the listener's subscription")
        run = subprocess.Popen([str(ROOT / 'oddchain'), 'run', 'truss', '--duration', '20', '--json',
                                '--work-dir', str(work)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: first.is_file() or run.poll() is not None, 120, what="the listener's first state")
        assert first.is_file(), f'the run ended (exit {run.returncode}) before the listener got a state'
        os.kill(listener.pid, signal.SIGSTOP)
        log = work / 'logs' / 'chain_bridge.log'
        wait_for(lambda: 'tick loop ended' in log.read_text(), 120, what='the last tick')
        time.sleep(0.5)                           # the bridge waits for the listener's acknowledgement now
        nodes = children(run.pid)
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=30)
    finally:
        reap(run, listener)
    assert run.returncode == 130, err
    s = json.loads(out)
    assert s['interrupted'] == 'SIGINT' and s['ticks'] == 2000, s.get('error')
    assert 'snapping' in s and not s.get('error'), s.get('error')
    assert_no_leftovers(nodes)


def test_a_chain_whose_dynamics_are_singular_is_refused_before_any_process_starts(tmp_path):
    """An overdamped free chain without substrate friction: one line, before the launch (it took a
    failed launch of every process and the bridge's traceback)."""
    path = tmp_path / 'free.yaml'
    path.write_text('name: free\nparameters:\n  n_vertices: 5\n  left_end: free\n  right_end: free\n'
                    '  initial_kick: 1.0e-3\n  duration: 1.0\n  analysis: generic\n')
    r = oddchain('run', str(path), '--transport', 'dds')
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1 and 'singular' in lines[0] and 'mass > 0' in lines[0], r.stderr
    assert 'launch' not in r.stdout + r.stderr
