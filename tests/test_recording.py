"""Recording over real DDS: the recorder process, a publisher process, an independent reader."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers, oddchain, pid_alive, reap, wait_for
from oddchain_nodes.core.mcap_io import read_recording
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_profile import SHM_LOCK_TIMEOUT_S, fastdds_ports, fresh_domain_id, port_domain
from oddchain_nodes.dds_run import bridge_tick_topics, per_tick_topics, recording_against_run, run_dds
from oddchain_nodes.loadgen import expected, publishes_at, topics
from sim_bridge.topics import angle_topic, torque_topic, vertex_name

pytestmark = pytest.mark.integration
N = 4


def _start(module: str, *params: str, log) -> subprocess.Popen:
    cmd = [sys.executable, '-m', module, '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _recorder(tmp_path, out, *extra, log):
    tops = ','.join(f'{t}={ty}' for t, ty in topics(N).items())
    return _start('oddchain_nodes.recorder_node', f'output:={out}', f'topics:=[{tops}]',
                  f'stats_path:={tmp_path / "stats.json"}', *extra, log=log)


def _msg_fields(m) -> dict:
    """Field values of a ROS message or a rosbags message, as plain Python values."""
    names = m.get_fields_and_field_types().keys() if hasattr(m, 'get_fields_and_field_types') else \
        [n for n in m.__dataclass_fields__ if not n.startswith('__')]
    out = {}
    for n in names:
        v = getattr(m, n)
        if hasattr(v, 'sec') and hasattr(v, 'nanosec'):
            v = (v.sec, v.nanosec)
        elif isinstance(v, np.ndarray):
            v = v.tolist()
        elif not isinstance(v, (int, float, str, bool)):
            v = list(v)
        out[n] = v
    return out


def test_recorded_run_decodes_with_rosbags_and_equals_what_was_published(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = tmp_path / 'load.mcap'
    with open(tmp_path / 'rec.log', 'w') as log:
        rec = _recorder(tmp_path, out, log=log)
        gen = _start('oddchain_nodes.loadgen', f'n_vertices:={N}', 'duration:=2.0',
                     f'result_path:={tmp_path / "lg.json"}', log=log)
        try:
            assert gen.wait(timeout=60) == 0
            rec.send_signal(signal.SIGINT)
            assert rec.wait(timeout=20) == 0
        finally:
            reap(rec, gen)
    published = json.loads((tmp_path / 'lg.json').read_text())['published']
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['lost'] == 0
    # An independent reader (rosbags, with the definitions from the file itself) decodes everything.
    got: dict[str, list] = {}
    with AnyReader([out], default_typestore=get_typestore(Stores.EMPTY)) as r:
        assert {c.topic for c in r.connections} >= set(topics(N))
        for conn, _t, raw in r.messages():
            got.setdefault(conn.topic, []).append(r.deserialize(raw, conn.msgtype))
    for topic, count in published.items():
        ticks = [k for k in range(200) if publishes_at(topic, k)]
        assert len(got.get(topic, [])) == count == len(ticks), topic
        for k, m in zip(ticks, got[topic]):
            assert _msg_fields(m) == _msg_fields(expected(topic, k, N)), (topic, k)


def test_sigkill_loses_at_most_the_last_chunk(tmp_path):
    out = tmp_path / 'killed.mcap'
    chunk = 1.0
    with open(tmp_path / 'rec.log', 'w') as log:
        rec = _recorder(tmp_path, out, f'chunk_seconds:={chunk}', log=log)
        gen = _start('oddchain_nodes.loadgen', f'n_vertices:={N}', 'duration:=6.0', log=log)
        try:
            wait_for(lambda: out.exists() and out.stat().st_size > 20_000, 60, what='the recording to grow')
            time.sleep(1.5)
            kill_ns = time.time_ns()
            rec.send_signal(signal.SIGKILL)
            rec.wait(timeout=10)
            assert gen.wait(timeout=60) == 0
        finally:
            reap(rec, gen)
    assert not pid_alive(rec.pid)
    got = read_recording(out)
    assert not got.complete
    last = max(m.log_time_ns for m in got.messages)
    # Everything older than one chunk (plus the 50 ms poll of the take loop) before the kill survived.
    assert last >= kill_ns - (chunk + 0.1) * 1e9, (kill_ns - last) / 1e9
    # ... as an unbroken prefix of every topic.
    for topic in topics(N):
        ticks = [m.tick for _r, m in got.decoded(topic)] if topic != '/chain/markers' else \
            [2 * m.frame for _r, m in got.decoded(topic)]
        assert ticks == [k for k in range(len(ticks) * (2 if topic == '/chain/markers' else 1))
                         if publishes_at(topic, k)], topic
    r = oddchain('analyze', str(out), '--json')
    assert r.returncode == 0, r.stderr
    assert 'warning: ' in r.stderr and 'truncated recording' in r.stderr
    assert json.loads(r.stdout)['complete'] is False


def test_dds_run_records_every_tick_and_replay_reproduces_it(tmp_path):
    """A real truss run over DDS with --record, then the recording replayed into a second recorder."""
    first = tmp_path / 'truss.mcap'
    r = oddchain('run', 'truss', '--duration', '2', '--json', '--record', str(first), '--work-dir', str(tmp_path / 'run'),
                 '--plots', str(tmp_path / 'plots'))
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    rec = run['recording']
    # --plots: analyze's figures, from this recording (kept: it was asked for)
    assert sorted(Path(p).name for p in run['plots']) == sorted(p.name for p in (tmp_path / 'plots').iterdir()) == [
        'com_spectrum.png', 'kymograph_angles.png', 'kymograph_torques.png', 'locomotion.png', 'modes.png',
        'phase_portrait.png']
    assert rec['lost'] == 0 and rec['missing_vs_ticks'] == 0 and rec['bridge_ticks'] == run['ticks'] == 200, \
        {k: rec.get(k) for k in ('lost', 'missing_vs_ticks', 'missing_by_topic', 'bridge_ticks')}
    got = read_recording(first)
    counts = got.counts()
    for topic in ('/chain/state', '/clock'):
        assert counts[topic] == 200, topic
    # A tick whose torques were not all in after tick_resend had its readings sent again: each vertex
    # then sent its angle again, and the torque too where it had answered (a loaded machine does that).
    again = run['tick_resends']
    for i in range(4):
        for k, extra in (('encoder', (again, again)), ('angle', (again, again)), ('torque', (0, again))):
            topic = f'/chain/v{i:02d}/{k}'
            assert 200 + extra[0] <= counts[topic] <= 200 + extra[1], (topic, counts[topic], again)
    meta = got.run_metadata()
    assert meta['scenario'] == 'truss' and meta['parameters']['ko'] == run['ko_over_b'] * 0.02
    assert len(meta['git_revision']) >= 40 and 'seed' in meta
    # The states in the file are the bridge's trajectory: state k = positions at the start of tick k.
    traj = np.load(run['trajectory_npz'])
    states = [m for _r, m in got.decoded('/chain/state')]
    assert [s.tick for s in states] == list(range(1, 201))
    pos = np.array([np.column_stack([s.x, s.y]) for s in states[:-1]])
    assert np.array_equal(pos, traj['positions'][1:])

    # Replay at 2x into a fresh recorder: the same bytes, in the same order (a replay at 2x under load
    # used to record every topic out of order, README Recordings).
    tops = [t for t in counts if counts[t]]
    fast = _replayed(tmp_path, first, got, tops, rate=2)
    for t in tops:
        assert _data(fast, t) == _data(got, t), t
    # The rate, at 0.5x: twice the time. Not at 2x: a lockstep recording is dense (4000 messages in
    # ~0.5 s), so at 2x the replay runs at one process's publish limit, and one stall of this machine
    # (up to ~80 ms, bench response) moves the 0.25 s span by a third: a fresh-clone CI run got 0.175 s.
    slow = _replayed(tmp_path, first, got, tops, rate=0.5)
    assert all(_data(slow, t) == _data(got, t) for t in tops)
    assert _span(slow) == pytest.approx(_span(got) * 2, rel=0.15, abs=0.05)


PAUSE_S = 2.5      # [s] the recorder held up: over twice Fast DDS's default 1 s port health check


@pytest.mark.parametrize('clock', ['realtime', 'lockstep'])
def test_a_recorder_held_up_for_seconds_keeps_its_port_and_loses_nothing(tmp_path, monkeypatch, clock):
    """A run's recorder stopped (SIGSTOP) for 2.5 s and continued. With Fast DDS's default
    health check (1 s) every process that had the recorder's SHM port open took it for dead: the port
    was reset, everything queued in it lost, and in some runs the recorder never received again
    (dds_profile.RECORDER_HEALTH_CHECK_MS). With the recorder's 5 s check its port stays, and with the
    senders' segments of a recorded run (dds_profile.segment_for) what they sent during the pause is
    still there when it wakes: every state, clock, encoder reading, angle and torque is in the file,
    to the last tick. A lockstep run, which ticks faster than its senders' segments were sized for,
    waits for its recorder instead (bridge_node.RECORDER_LAG_TICKS): without that, 500-670 of every
    vertex's angles and torques were lost. A recorder stopped while it holds its port's lock stops
    the run instead, and lacks about one message of each sender a second of the stop (checked
    below). On a domain with no old ports: a port that a process killed earlier in the session left
    behind is reused with the settings of its first owner (README Known gaps, clean-shm)."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(fresh_domain_id()))
    ov = {'duration': '8' if clock == 'realtime' else '60'}      # lockstep: ~400 ticks/s, the pause mid-run
    scn = load('truss', ov)
    held: dict = {}

    def on_start(launcher):
        def go():
            log = tmp_path / 'chain_bridge.log'
            wait_for(lambda: log.is_file() and 'tick loop started' in log.read_text(), 60,
                     what='the bridge to start ticking')
            time.sleep(2.0)
            held['pid'] = pid = launcher.pids()['/chain/recorder']
            os.kill(pid, signal.SIGSTOP)
            held['stop_ns'] = time.time_ns()            # the clock of the senders' source timestamps
            try:
                time.sleep(PAUSE_S)
            finally:
                held['cont_ns'] = time.time_ns()
                os.kill(pid, signal.SIGCONT)
                held['done'] = True
        threading.Thread(target=go, daemon=True).start()
    out = run_dds(scn, ov, clock=clock, log_dir=tmp_path, record=tmp_path / 'held.mcap', on_start=on_start,
                  say=lambda s: None)
    assert not out.get('error') and held.get('done'), (out.get('error'), held)
    rec = out['recording']
    ticks = round(float(ov['duration']) / scn.chain.control_period)
    assert rec['bridge_ticks'] == out['ticks'] == ticks and 'problem' not in rec, \
        {k: rec.get(k) for k in ('bridge_ticks', 'problem', 'missing_by_topic')}
    assert len(rec['topics']) >= 2 + 4 + 8                    # state, clock, encoders, angles and torques
    # A reset loses the whole pause (231-251 per topic seen). Kept, with Fast DDS's 512 KiB segments
    # the senders reclaimed the oldest buffers: 166-185 of the bridge's 250 states, encoder readings
    # and clock ticks, and up to 13 of a vertex's angles and torques, were gone (2026-12-21; the
    # same with ODDCHAIN_SHM_SEGMENT_BYTES=0). With the recorded run's segments: none in 3 of 3 runs
    # (2.5 and 4.5 s pauses), and none at N = 12 with 4.5 s.
    got = read_recording(tmp_path / 'held.mcap')
    assert got.complete
    sent = np.array(sorted(m.publish_time_ns for m in got.messages if m.topic == '/chain/state'))
    assert len(sent) and sent[0] > 0, len(sent)                  # stamped by the bridge
    # The longest the run published no state during the stop, less the lockstep run's waits for the
    # recorder: how long it stood still by itself. A reader stopped while it holds its SHM port's lock
    # holds every sender to it (README, Recordings): the run stands still, and each sending thread
    # loses about one message a second of the stop (dds_profile.SHM_LOCK_TIMEOUT_S, with the CI run
    # that showed it).
    lo, hi = np.maximum(sent[:-1], held['stop_ns']), np.minimum(sent[1:], held['cont_ns'])
    still_s = float(np.max(hi - lo, initial=0)) / 1e9 - out.get('recorder_waits', {}).get('seconds', 0.0)
    pause_ticks = PAUSE_S / scn.chain.control_period
    missing = {t: max(v['lost'], rec['missing_by_topic'].get(t, 0)) for t, v in rec['topics'].items()}
    if still_s < SHM_LOCK_TIMEOUT_S:
        assert all(n <= 0.01 * pause_ticks for n in missing.values()), {t: n for t, n in missing.items() if n}
        assert rec['missing_vs_ticks'] <= 0.01 * pause_ticks, rec['missing_by_topic']
    else:
        # At most one message a timeout of each process: the bridge's state, clock and readings, a
        # vertex's angle and torque.
        owner = dict.fromkeys(bridge_tick_topics(scn), 'bridge')
        owner.update({topic(i): vertex_name(i) for i in range(scn.chain.n_vertices) for topic in (angle_topic, torque_topic)})
        by_sender = Counter()
        for t, n in missing.items():
            by_sender[owner.get(t, t)] += n
        bound = math.ceil(PAUSE_S / SHM_LOCK_TIMEOUT_S)
        assert all(n <= bound for n in by_sender.values()), (still_s, {k: n for k, n in by_sender.items() if n})
    if clock == 'lockstep':          # it kept behind the stopped recorder, and did not give up on it
        # It never went on more than RECORDER_LAG_TICKS ahead: the bridge published at most that many
        # states while the recorder was stopped (their source timestamps; without the wait, ~1000 ticks
        # in the pause). Whether the bridge waited (recorder_waits.ticks) is not checked: the run can
        # stand still by itself instead (above). A fresh-clone CI (2026-12-22) had the bridge still for 2
        # s of the pause and then wait the last 0.33 s; a later one that day, still for the whole pause
        # (no wait, never more than 23 ticks ahead, nothing lost); the joined-recorder test of test_live
        # saw it twice in ~14 runs.
        from sim_bridge.bridge_node import RECORDER_LAG_TICKS
        w = out['recorder_waits']
        assert w['max_ahead_ticks'] <= RECORDER_LAG_TICKS and not w['gave_up'], w
        in_pause = np.count_nonzero((sent > held['stop_ns']) & (sent < held['cont_ns']))
        assert in_pause <= RECORDER_LAG_TICKS + 1, (in_pause, w)
    assert_no_leftovers(list(out['pids'].values()))


def test_a_recording_that_ends_before_the_run_is_counted_against_the_runs_ticks():
    """The recorder counts what is missing up to the last state it got; one that stopped receiving at
    tick 1016 of 2500 (seen with the default health check) said nothing was missing."""
    scn = load('truss', {})
    per_tick = per_tick_topics(scn, 'realtime')
    assert per_tick[:2] == ['/chain/state', '/clock'] and len(per_tick) == 6        # + 4 encoders
    topics = {t: {'messages': 1016, 'lost': 0} for t in per_tick}
    topics['/chain/v01/angle'] = {'messages': 1016, 'lost': 0}
    stats = {'bridge_ticks': 1016, 'missing_vs_ticks': 0, 'missing_by_topic': {}, 'topics': topics}
    got = recording_against_run(stats, 2500, per_tick)
    assert got['missing_by_topic'] == {t: 1484 for t in per_tick} and got['missing_vs_ticks'] == 6 * 1484
    assert got['run_ticks'] == 2500 and 'tick 1016 of the run\'s 2500' in got['problem']
    assert stats['missing_vs_ticks'] == 0                       # a new dict
    complete = dict(stats, bridge_ticks=2500)
    assert recording_against_run(complete, 2500, per_tick) is complete
    assert recording_against_run(stats, None, per_tick) is stats     # a run that wrote no result


def _data(c, topic: str) -> list[bytes]:
    return [m.data for m in c.messages if m.topic == topic]


def _span(c) -> float:
    return (c.messages[-1].log_time_ns - c.messages[0].log_time_ns) * 1e-9


def _replayed(tmp_path, recording, contents, tops, rate: float):
    """``oddchain replay`` of ``recording`` at ``rate`` into a fresh recorder; what that recorded."""
    out = tmp_path / f'replayed-{rate:g}x.mcap'
    with open(tmp_path / f'rec-{rate:g}x.log', 'w') as log:
        rec = _start('oddchain_nodes.recorder_node', f'output:={out}', 'discover:=false',
                     'topics:=[' + ','.join(f'{t}={contents.topics[t]}' for t in tops) + ']',
                     f'stats_path:={tmp_path / f"stats-{rate:g}x.json"}', log=log)
        try:
            rp = oddchain('replay', str(recording), '--rate', f'{rate:g}', '--wait', '30', '--json')
            assert rp.returncode == 0, rp.stderr
            assert json.loads(rp.stdout)['unacknowledged_topics'] == [], rp.stderr   # all delivered before it exits
            rec.send_signal(signal.SIGINT)
            assert rec.wait(timeout=20) == 0
        finally:
            reap(rec)
    assert_no_leftovers([rec.pid])
    return read_recording(out)


def _listening_ports(domain: int) -> dict[int, int]:
    """Fast DDS SHM ports of ``domain`` that a live process listens on (their ``_el`` lock exists): port -> size."""
    return {p: f.stat().st_size for p, f in fastdds_ports().items()
            if port_domain(p) == domain and f.with_name(f.name + '_el').exists()}


def test_recorder_listens_on_a_deep_shared_memory_port(tmp_path):
    """The recorder's Fast DDS profile takes effect: its SHM listening ports are far larger than a
    default participant's (65 536 descriptors against Fast DDS's 512), on a domain with no old ports."""
    domain = fresh_domain_id()
    env = {'ROS_DOMAIN_ID': str(domain)}
    sizes, codes = {}, {}
    with open(tmp_path / 'rec.log', 'w') as log:
        for who, cmd in (('recorder', [sys.executable, '-m', 'oddchain_nodes.recorder_node', '--ros-args', '-p',
                                       f'output:={tmp_path / "r.mcap"}', '-p',
                                       'topics:=[/chain/state=oddchain_msgs/msg/ChainState]']),
                         ('default', [sys.executable, '-c', 'import rclpy, time; rclpy.init(); '
                                      'n = rclpy.create_node("plain"); time.sleep(30)'])):
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                 env={**os.environ, **env})
            try:
                wait_for(lambda: len(_listening_ports(domain)) >= 1, 30, what=f'the {who} to listen')
                sizes[who] = max(_listening_ports(domain).values())
            finally:
                p.send_signal(signal.SIGINT)
                try:
                    codes[who] = p.wait(timeout=20)
                finally:
                    reap(p)
            wait_for(lambda: not _listening_ports(domain), 20, what=f'the {who} to close its ports')
    assert sizes['recorder'] > 20 * sizes['default'], sizes
    # Signalled while it was still starting (its ports had just appeared), the recorder still stops
    # cleanly: exit 0, a readable file (it used to die of KeyboardInterrupt there, or hang once).
    assert codes['recorder'] == 0, (codes, (tmp_path / 'rec.log').read_text()[-2000:])
    assert read_recording(tmp_path / 'r.mcap').complete


@pytest.mark.integration
def test_a_replay_recorded_by_oddchain_record_holds_the_same_messages_and_its_run(tmp_path):
    """``oddchain record`` of an ``oddchain replay``: the replay says what it replays on /oddchain/run_info
    (as a live run's bridge does), waits for the recorder's subscriptions, and the new file holds the
    same states, in order, with the original run's metadata; the recorder stops when the replay ends."""
    first = tmp_path / 'truss.mcap'
    r = oddchain('run', 'truss', '--duration', '2', '--transport', 'local', '--record', str(first))
    assert r.returncode == 0, r.stderr
    got = read_recording(first)
    again = tmp_path / 'again.mcap'
    rec = subprocess.Popen([str(ROOT / 'oddchain'), 'record', str(again), '--json', '--timeout', '60'],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        rp = oddchain('replay', str(first), '--wait', '60', '--json', timeout=180)
        out, err = rec.communicate(timeout=60)
    finally:
        reap(rec)
    assert rp.returncode == 0, rp.stderr
    assert rec.returncode == 0, err
    st = json.loads(out)
    assert st['stopped_because'] == 'run ended' and st['lost'] == 0, st
    new = read_recording(again)
    assert _data(new, '/chain/state') == _data(got, '/chain/state')
    meta = new.run_metadata()
    assert meta['scenario'] == 'truss' and meta['replayed_from'] == str(first) and meta['parameters'] == got.run_metadata()['parameters']
