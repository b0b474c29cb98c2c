"""Talking to a running emulation from a second process: ``oddchain topic | node | param | kick |
record`` (oddchain_nodes/live.py), over real DDS, against a real run; and their pure half
(core/introspect.py)."""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers, children, oddchain, reap, wait_for, where_stuck
from oddchain_nodes.core.introspect import message_to_dict, parse_value, rate_stats, to_yaml_block


@contextmanager
def running(work, *run_args):
    """``oddchain run RUN_ARGS --json --work-dir WORK`` going on while the block runs, from its first
    tick: yields (the process, its bridge's log, the run's node pids); killed at the end if still up."""
    run = subprocess.Popen([str(ROOT / 'oddchain'), 'run', *run_args, '--json', '--work-dir', str(work)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = work / 'logs' / 'chain_bridge.log'
        wait_for(lambda: log.is_file() and 'first tick done' in log.read_text(), 120, what='the first tick')
        yield run, log, children(run.pid)
    finally:
        reap(run)


def interrupt(run) -> dict:
    """Ctrl-C the run: it exits 130 with the summary of the ticks it did."""
    run.send_signal(signal.SIGINT)
    out, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    return json.loads(out)


# ------------------------------------------------------------------ pure
def test_a_message_becomes_a_dict_in_field_order_and_a_long_array_a_summary():
    from oddchain_msgs.msg import ChainState
    from sensor_msgs.msg import Image
    m = ChainState(tick=7, sim_time=0.07, x=[0.0, 0.075], angles=[math.pi, 3.0])
    d = message_to_dict(m)
    assert list(d) == ['stamp', 'sim_time', 'tick', 'x', 'y', 'vx', 'vy', 'angles', 'torques']
    assert d['stamp'] == {'sec': 0, 'nanosec': 0} and d['tick'] == 7 and d['x'] == [0.0, 0.075]
    assert json.loads(json.dumps(d)) == d                      # plain Python all through
    assert 'tick: 7' in to_yaml_block(d).splitlines()
    img = Image(height=2, width=3, encoding='mono8', step=3, data=bytes(range(6)))
    assert message_to_dict(img)['data'] == [0, 1, 2, 3, 4, 5]
    big = Image(data=bytes(1000))
    assert message_to_dict(big)['data'] == '<uint8[1000]>'
    assert message_to_dict(big, max_array=None)['data'] == [0] * 1000


def test_command_line_values_are_read_as_yaml_scalars():
    assert parse_value('0.01') == 0.01 and isinstance(parse_value('3'), int)
    assert parse_value('true') is True and parse_value('fast') == 'fast' and parse_value('[1, 2]') == [1, 2]
    assert parse_value('') == ''
    with pytest.raises(ValueError, match="value '\\[1, a\\]' is not allowed: a list must be non-empty and of one type"):
        parse_value('[1, a]')


def test_live_events_join_the_schedule_in_time_order_and_the_topic_name_is_one():
    from oddchain_nodes.core import recording_analysis
    from oddchain_nodes.core.scenario import ScheduleEvent, load, with_events
    from sim_bridge.topics import EVENTS_TOPIC
    assert recording_analysis.EVENTS_TOPIC == EVENTS_TOPIC          # the pure copy of the name
    scn = load('crawler-kicks')
    assert with_events(scn, []) is scn
    live = [ScheduleEvent(25.0, 'set', {'ko': 0.01}), ScheduleEvent(33.0, 'kick', {'vertex': 1})]
    merged = with_events(scn, live)
    assert [e.t for e in merged.schedule] == [20.0, 25.0, 33.0, 33.0, 46.0]
    assert merged.schedule[2] is scn.schedule[1] and merged.schedule[3] is live[1]   # scheduled first
    assert len(scn.schedule) == 3                                    # the scenario itself unchanged


def test_rate_from_receipt_times():
    s = rate_stats([0.0, 0.01, 0.02, 0.04], 1.0)
    assert s['count'] == 4 and s['rate_hz'] == pytest.approx(1 / (0.04 / 3))
    assert s['min_s'] == pytest.approx(0.01) and s['max_s'] == pytest.approx(0.02)
    one = rate_stats([5.0], 1.0)
    assert one['rate_hz'] == 0.0 and math.isnan(one['min_s'])


def test_an_attached_recording_whose_run_ended_long_after_its_last_message_says_it_may_end_early():
    from oddchain_nodes.live import END_SILENCE_S, end_silence_problem
    from oddchain_nodes.node_main import BRIDGE_GONE_S
    from sim_bridge.bridge_node import FLUSH_TIMEOUT_S
    # a healthy end: the bridge's flush (at most FLUSH_TIMEOUT_S) and the departure delay fit under it
    assert FLUSH_TIMEOUT_S + BRIDGE_GONE_S < END_SILENCE_S
    assert end_silence_problem(None, 10) == '' and end_silence_problem(0.02, 10) == ''
    assert end_silence_problem(END_SILENCE_S, 10) == ''
    msg = end_silence_problem(12.34, 4711)
    assert 'nothing came for 12.3 s before the run ended' in msg and 'tick 4711' in msg
    assert 'tick' not in end_silence_problem(12.34, None)


# ------------------------------------------------------------------ without a run
def test_with_no_run_each_command_says_so_in_one_line_and_exits_1(tmp_path):
    for args, says in ((['kick', '1', '--dy', '0.003', '--timeout', '0.5'], 'no bridge serves /chain/kick'),
                       (['node', 'list', '--timeout', '0.5'], 'no node on ROS_DOMAIN_ID='),
                       (['topic', 'echo', '/chain/state', '--timeout', '0.5'],
                        'no publisher of /chain/state on ROS_DOMAIN_ID='),
                       (['param', 'get', '/chain/v01', 'ko', '--timeout', '0.5'], 'node /chain/v01 has no parameter services'),
                       (['record', str(tmp_path / 'none.mcap'), '--timeout', '0.5'], 'no run on ROS_DOMAIN_ID='),
                       (['viz', '--timeout', '0.5'], 'no run on ROS_DOMAIN_ID=')):
        r = oddchain(*args, timeout=60)
        assert r.returncode == 1, (args, r.stderr)
        assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
        if says.startswith('no publisher'):
            assert 'within 0.5 s (nodes: ' in r.stderr and '; published now: ' in r.stderr, r.stderr
    # the usage errors side by side: each is refused before it starts DDS
    bad = (['kick', '-1'], ['topic', 'hz', '/x', '--window', '0'], ['topic', 'echo', '/x', '--count', '-2'],
           ['node', 'list', '--timeout', '0'], ['kick', '1', '--mode', 'push'], ['record', 'out.txt'],
           ['record', str(tmp_path), '--duration', '1'], ['record', 'x.mcap', '--duration', '-1'],
           ['record', 'x.mcap', '--chunk-seconds', '0'], ['viz', '--rate', '0'], ['viz', '--duration', '-1'])
    procs = [subprocess.Popen([str(ROOT / 'oddchain'), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for args in bad]
    for args, proc in zip(bad, procs):
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (args, err)
        assert 'is not allowed' in err or 'invalid choice' in err, (args, err)
    assert not (tmp_path / 'none.mcap').exists() and not list(tmp_path.glob('*.mcap'))


# ------------------------------------------------------------------ against a run
@pytest.mark.integration
def test_a_running_emulation_is_listed_echoed_measured_reset_and_kicked_from_outside(tmp_path):
    """A realtime truss over DDS; from other processes: its nodes and topics listed, its state echoed
    and its rate measured, vertex 1's ko read and set to 0 live (its motor stops; the others go on),
    a bad value and a fixed parameter refused, vertex 1 kicked once (counted by the bridge) and a
    kick of a vertex that does not exist refused. Then Ctrl-C: the run keeps what it did."""
    work = tmp_path / 'work'
    with running(work, 'truss', '--clock', 'realtime', '--duration', '600') as (run, _log, nodes):
        # the read-only commands side by side (each is its own process and DDS participant)
        looks = {name: subprocess.Popen([str(ROOT / 'oddchain'), *args], stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
                 for name, args in (('nodes', ['node', 'list', '--json', '--timeout', '20']),
                                    ('topics', ['topic', 'list', '--json', '--timeout', '20']),
                                    ('echo', ['topic', 'echo', '/chain/state', '--count', '3', '--json', '--timeout', '20']),
                                    ('hz', ['topic', 'hz', '/chain/state', '--window', '1', '--json', '--timeout', '20']),
                                    ('ko', ['param', 'get', '/chain/v01', 'ko', '--timeout', '20']))}
        got = {k: p.communicate(timeout=120) + (p.returncode,) for k, p in looks.items()}
        for k, (_out, err, rc) in got.items():
            assert rc == 0, (k, err)
        assert {'/chain/bridge', '/chain/v00', '/chain/v01', '/chain/v02', '/chain/v03'} <= set(json.loads(got['nodes'][0]))
        topics = {r['topic']: r for r in json.loads(got['topics'][0])}
        assert topics['/chain/state']['type'] == 'oddchain_msgs/msg/ChainState'

        def v01_angle_counts(rows=None):
            """A listing shows what discovery has found: on a loaded machine a participant's endpoints can
            come after the graph was still for a second (seen with 0.5 s; and once, in a make test of
            2026-12-14, none of vertex 1's topics yet), so a list may be taken again."""
            rows = rows or {r['topic']: r for r in json.loads(oddchain('topic', 'list', '--json', timeout=120).stdout)}
            row = rows.get('/chain/v01/angle', {})
            return (row.get('publishers'), row.get('subscribers')) == (1, 2)
        if not v01_angle_counts(topics):
            wait_for(v01_angle_counts, 60, interval=0.5, what='/chain/v01/angle: 1 publisher, 2 subscribers')
        states = [json.loads(line) for line in got['echo'][0].splitlines()]
        assert len(states) == 3 and len(states[0]['x']) == 4
        assert states[0]['tick'] < states[1]['tick'] < states[2]['tick']
        hz = json.loads(got['hz'][0])
        assert hz['count'] >= 2 and hz['rate_hz'] > 0 and hz['type'] == 'oddchain_msgs/msg/ChainState'
        assert json.loads(got['ko'][0]) == pytest.approx(0.006)          # the truss scenario's ko

        r = oddchain('param', 'set', '/chain/v01', 'ko', '0.0071bit', '--timeout', '20', timeout=120)
        assert r.returncode == 0 and 'set /chain/v01 ko = 0.0060066' in r.stdout, r.stderr    # 846 mN m/rad per bit
        r = oddchain('param', 'set', '/chain/v01', 'ko', '5deg', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and "ko = '5deg' is not allowed: deg (an angle) is for tilt" in r.stderr, r.stderr
        r = oddchain('param', 'set', '/chain/v01', 'ko', '0', '--timeout', '20', timeout=120)
        assert r.returncode == 0 and 'set /chain/v01 ko = 0' in r.stdout, r.stderr
        r = oddchain('param', 'set', '/chain/v01', 'ko', 'fast', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and "refused ko = 'fast': ko = 'fast' is not allowed: must be a number" in r.stderr, r.stderr
        r = oddchain('param', 'set', '/chain/v01', 'index', '3', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and 'index cannot change at run time' in r.stderr, r.stderr
        r = oddchain('kick', '1', '--dy', '0.003', '--timeout', '20', timeout=120)
        assert r.returncode == 0 and 'kicked vertex 1' in r.stdout, r.stderr
        r = oddchain('kick', '9', '--dy', '0.003', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and 'vertex = 9 is not allowed: must be in [0, 3]' in r.stderr, r.stderr
        time.sleep(1.0)                  # a second of the run with vertex 1's motor off
        s = interrupt(run)
    assert s.get('kicks') == 1 and s['interrupted'] == 'SIGINT', s          # no 'kicks': no result from the bridge
    tq = np.load(work / 'result.json.npz')['torques']
    on = np.flatnonzero(tq[:, 1])
    assert on.size > 50, 'vertex 1 commanded before its ko was set to 0'
    off = int(on[-1]) + 1
    assert len(tq) - off >= 50, (off, len(tq))            # ... and nothing from then to the end,
    assert np.all(np.count_nonzero(tq[off:, [0, 2, 3]], axis=0) > 0.9 * (len(tq) - off))   # the others on
    assert_no_leftovers(nodes)


@pytest.mark.integration
def test_a_live_set_of_the_bridge_and_a_kick_are_applied_recorded_and_analysed_like_scheduled_ones(tmp_path):
    """tau_max set on the bridge while a realtime run goes on: pushed to every vertex, the bridge's own
    bound from the next tick, published on /chain/events and recorded; a kick too. The run's summary
    and the recording's analysis both count the saturation against the tau_max in force (against
    the scenario's 0.012 N m no torque of this truss ever saturates). Bad values and the start-up
    parameters are refused with the reason."""
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.core.recording_analysis import analyze
    work, mcap = tmp_path / 'work', tmp_path / 'live.mcap'
    with running(work, 'truss', '--clock', 'realtime', '--duration', '600', '--set', 'analysis=generic',
                 '--record', str(mcap)) as (run, log, nodes):
        time.sleep(2.0)                       # two seconds of the truss snapping with the scenario's tau_max
        r = oddchain('param', 'set', '/chain/bridge', 'tau_max', '0.001', '--timeout', '20', timeout=120)
        assert r.returncode == 0, r.stderr
        wait_for(lambda: 'live set at t =' in log.read_text(), 30, what='the bridge to apply the live set')
        for node in ('/chain/bridge', '/chain/v01'):
            r = oddchain('param', 'get', node, 'tau_max', '--timeout', '20', timeout=120)
            assert r.returncode == 0 and json.loads(r.stdout) == 0.001, (node, r.stdout, r.stderr)
        r = oddchain('param', 'set', '/chain/bridge', 'tau_max', '-1', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and 'tau_max = -1.0 is not allowed: must be > 0' in r.stderr, r.stderr
        r = oddchain('param', 'set', '/chain/bridge', 'scenario', 'wave', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and 'scenario cannot change at run time' in r.stderr, r.stderr
        r = oddchain('kick', '1', '--dy', '0.002', '--timeout', '20', timeout=120)
        assert r.returncode == 0, r.stderr
        # a late reader of /chain/events gets every change made so far (transient local, as offered)
        r = oddchain('topic', 'echo', '/chain/events', '--count', '2', '--json', '--timeout', '20', timeout=120)
        assert r.returncode == 0, r.stderr
        echoed = [json.loads(line) for line in r.stdout.splitlines()]
        assert [e['kind'] for e in echoed] == ['set', 'kick'] and json.loads(echoed[0]['args_json']) == {'tau_max': 0.001}
        time.sleep(1.0)
        s = interrupt(run)
    ev = s['live_events']
    assert [list(e)[1] for e in ev] == ['set', 'kick'] and ev[0]['set'] == {'tau_max': 0.001}, ev
    assert ev[1]['kick'] == {'vertex': 1, 'mode': 'displacement', 'dx': 0.0, 'dy': 0.002} and ev[0]['t'] < ev[1]['t']
    assert s['kicks'] == 1 and s['parameter_push_failures'] == 0
    tq = np.abs(np.load(work / 'result.json.npz')['torques'])
    t_set = int(round(ev[0]['t'] / 0.01))
    assert tq[:t_set].max() > 0.002 and tq[t_set:].max() <= 0.001       # the bridge's bound follows
    assert not np.any(tq >= 0.012)                                     # the scenario's own: never reached
    assert s['saturated_fraction'] > 0.2, s['saturated_fraction']
    contents = read_recording(mcap)
    assert contents.count('/chain/events') == 2
    a = analyze(contents)
    assert a['live_events'] == ev
    assert a['saturated_fraction'] == pytest.approx(s['saturated_fraction'], rel=0.02)
    assert_no_leftovers(nodes)


@pytest.mark.integration
def test_a_live_set_and_kick_in_lockstep_give_the_run_scheduled_ones_at_the_same_ticks_give(tmp_path):
    """ko set on the bridge and a kick during a lockstep run are applied at the start of a tick,
    exactly as scheduled ones: the local run with them in its schedule, at the ticks the bridge
    reports, has the same trajectory to 1e-9 rad. Its truss figures, from the run and from its recording,
    are labelled with the ko set live (the scenario's is 0.006)."""
    from oddchain_nodes.core.local_run import run_local
    from oddchain_nodes.core.scenario import load
    work = tmp_path / 'work'
    mcap = tmp_path / 'lockstep.mcap'
    # A run far longer than the test, stopped with Ctrl-C 3 s of wall-clock time after the kick: a
    # lockstep truss ticks at ~500 ticks/s here, so a 30 s run could end (6 s) before the kick's
    # command had found the bridge (seen 2026-12-22: 2 of 8 runs).
    with running(work, 'truss', '--duration', '600', '--record', str(mcap)) as (run, _log, nodes):
        r = oddchain('param', 'set', '/chain/bridge', 'ko', '0.009', '--timeout', '20', timeout=120)
        k = oddchain('kick', '2', '--dx', '0.001', '--dy', '-0.004', '--timeout', '20', timeout=120)
        time.sleep(3.0)
        s = interrupt(run)
    assert r.returncode == 0 and k.returncode == 0, (r.stderr, k.stderr)
    ev = s['live_events']
    assert [list(e)[1] for e in ev] == ['set', 'kick'] and ev[0]['set'] == {'ko': 0.009}, ev
    assert 0 < ev[0]['t'] < ev[1]['t'] < s['sim_time_s'] - 1.0, (ev, s['sim_time_s'])
    dth = np.load(work / 'result.json.npz')['dtheta']
    assert len(dth) >= s['ticks'] >= 1000, (len(dth), s['ticks'])
    up_to = {'duration': f'{(len(dth) + 5) * 0.01:.2f}'}        # the local runs: as far as the DDS run got
    scn = load('truss', up_to)
    scn.schedule = [*scn.schedule, *_as_events(ev, scn)]
    local = run_local(scn)
    assert np.max(np.abs(dth - np.array(local.recording.dtheta)[:len(dth)])) < 1e-9
    # the truss figures are labelled with the ko in force at the end, by the run and from its recording
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.core.recording_analysis import analyze
    b = scn.chain.mean_b
    a = analyze(read_recording(mcap))
    assert s['ko_over_b'] == pytest.approx(0.009 / b) and a['ko_over_b'] == pytest.approx(0.009 / b)
    assert a['live_events'] == ev and a['snapping'] and s['snapping']
    # `oddchain scenario RECORDING.mcap --yaml`: the run the file holds, the live changes in its
    # schedule, written out as a scenario file; run again (locally) it is the recorded run.
    from oddchain_nodes.core.recording_analysis import scenario_of_recording
    again = scenario_of_recording(read_recording(mcap))
    assert [(e.t, e.kind) for e in again.schedule] == [(e.t, e.kind) for e in scn.schedule]
    r = oddchain('scenario', str(mcap), '--yaml')
    assert r.returncode == 0, r.stderr
    (tmp_path / 'again.yaml').write_text(r.stdout)
    rerun = run_local(load(str(tmp_path / 'again.yaml'), up_to))
    assert np.max(np.abs(np.array(rerun.recording.dtheta)[:len(dth)] - dth)) < 1e-9
    assert_no_leftovers(nodes)


def _as_events(entries, scn):
    """Schedule entries {t, set|kick: {...}} as ScheduleEvents checked against ``scn``."""
    from oddchain_nodes.core.scenario import parse_event
    return [parse_event(e, scn.chain, scn.duration, 'live') for e in entries]


@pytest.mark.integration
def test_a_recorder_that_joins_a_lockstep_run_records_it_to_its_end_with_what_was_done_before(tmp_path):
    """``oddchain record`` started while a lockstep truss goes on, after ko was set live: the file holds
    the run's metadata (from the bridge), every state from the tick it joined to the run's last (the
    bridge waits for its acknowledgements), no loss, the live set made before it joined (transient
    local), and it stops by itself when the run ends. Its analysis is the run's: snapping, labelled
    with the live ko, at the run's frequency to within one FFT bin of the shorter window."""
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.core.recording_analysis import analyze
    from oddchain_nodes.live import END_SILENCE_S
    work, mcap = tmp_path / 'work', tmp_path / 'joined.mcap'
    # 90 s: ~13 s of wall-clock time here (a 60 s run took 9 s on 2026-12-22), against the ~5-8 s the
    # set and the recorder's joining take, which do not get shorter on a faster machine (discovery).
    with running(work, 'truss', '--duration', '90') as (run, log, nodes):
        r = oddchain('param', 'set', '/chain/bridge', 'ko', '0.009', '--timeout', '20', timeout=120)
        assert r.returncode == 0, r.stderr
        wait_for(lambda: 'live set at t =' in log.read_text(), 30, what='the bridge to apply the live set')
        # 150 s: the run takes 13-35 s here with the recorder; one still going then is stuck, and the
        # failure says where (conftest.where_stuck; it once hung before making its file: 2026-12-24)
        rec = oddchain('record', str(mcap), '--json', '--timeout', '20', timeout=150)
        out, err = run.communicate(timeout=300)
    assert run.returncode == 0, err
    assert rec.returncode == 0, rec.stderr
    s, st = json.loads(out), json.loads(rec.stdout)
    assert st['stopped_because'] == 'run ended' and st['attached'] is True
    assert 0 < st['first_tick'] <= st['all_topics_from_tick'] < st['last_tick'] == s['ticks'] == 9000, st
    assert st['lost'] == 0 and st['missing_vs_ticks'] == 0, st
    assert 'problem' not in st and 0 <= st['silent_before_end_s'] < END_SILENCE_S, st   # it had it all to the end
    contents = read_recording(mcap)
    assert contents.complete
    assert contents.count('/chain/state') == st['last_tick'] - st['first_tick'] + 1
    assert contents.run_metadata()['scenario'] == 'truss' and contents.run_metadata()['clock'] == 'lockstep'
    ev = s['live_events']
    assert len(ev) == 1 and ev[0]['set'] == {'ko': 0.009} and ev[0]['t'] < st['first_tick'] * 0.01, (ev, st)
    a = analyze(contents)
    assert a['live_events'] == ev
    assert a['snapping'] and s['snapping']
    b = load_chain_b('truss')
    assert a['ko_over_b'] == pytest.approx(0.009 / b) == pytest.approx(s['ko_over_b'])
    t0, t1 = a['analysis_window_s']
    assert abs(a['snap_frequency_hz'] - s['snap_frequency_hz']) <= 1.0 / (t1 - t0), (a['snap_frequency_hz'], s)
    r = oddchain('info', str(mcap), timeout=120)
    assert r.returncode == 0 and 'joined the run going on (oddchain record)' in r.stdout, r.stdout
    assert f'Run again: ./oddchain scenario {mcap} --yaml > again.yaml' in r.stdout, r.stdout
    # the simulated span it holds, and the lockstep run's pace against the wall clock of its log times
    assert f's of the run\'s clock, ticks {st["first_tick"]} to {st["last_tick"]} (' in r.stdout, r.stdout
    assert re.search(r'states, [0-9.]+x realtime\)', r.stdout), r.stdout
    assert_no_leftovers(nodes)


def _recorder_files(tmp_path, names) -> tuple[dict, dict]:
    """Each recorder's MCAP file and stderr file, by name."""
    return {k: tmp_path / f'{k}.mcap' for k in names}, {k: tmp_path / f'{k}.err' for k in names}


def _states_in(mcap) -> int:
    """The states in a recording being written: 0 before its first chunk with some."""
    from oddchain_nodes.core.mcap_io import RecordingError, read_recording
    try:
        return read_recording(mcap).count('/chain/state')
    except (FileNotFoundError, RecordingError):            # not yet, or only its first bytes
        return 0


def _start_recorders(mcaps, errs, **extra_args) -> dict:
    """An ``oddchain record --json`` per name (``extra_args[name]``: more arguments), its stderr to
    ``errs[name]``; with PYTHONFAULTHANDLER, so that one stuck can be asked for its stacks
    (:func:`_wait_recording`)."""
    env = {**os.environ, 'PYTHONFAULTHANDLER': '1'}
    return {k: subprocess.Popen([str(ROOT / 'oddchain'), 'record', str(mcaps[k]), '--json', '--timeout', '20',
                                 *extra_args.get(k, [])], stdout=subprocess.PIPE, stderr=errs[k].open('w'), text=True,
                                env=env) for k in mcaps}


def _wait_recording(condition, procs, errs) -> None:
    """Wait up to 60 s for ``condition`` (the recorders recording); else abort those still running,
    so that their stderr shows where each was, with their native stacks (``where_stuck``; once, a
    recorder made no file in 60 s, past its --timeout of 20 s, and said nothing: 2026-12-24)."""
    try:
        wait_for(condition, 60, interval=0.2, what='the recorders to record')
    except BaseException:
        native = {k: where_stuck(p.pid) for k, p in procs.items() if p.poll() is None}
        time.sleep(1.0)
        raise AssertionError({k: (errs[k].read_text()[-4000:], native.get(k)) for k in procs}) from None


def _pid_of(pids, module: str) -> int:
    """The one of ``pids`` whose command line runs ``module``."""
    found = [p for p in pids if module.encode() in Path(f'/proc/{p}/cmdline').read_bytes()]
    assert len(found) == 1, (module, found)
    return found[0]


@pytest.mark.integration
def test_a_lockstep_run_keeps_behind_a_recorder_that_joined_it_while_it_is_held_up_and_not_one_that_left_or_was_killed(tmp_path):
    """Three ``oddchain record`` join a lockstep truss: one is stopped (SIGSTOP) for 2.5 s mid-run and
    continued, one records 2 s and leaves, one is killed (SIGKILL) after that pause. The run waits for
    the stopped one (sim_bridge.recorder_pace: never more than RECORDER_LAG_TICKS ahead of it) and so
    it loses nothing, to the run's last tick; a joining recorder used to get no such wait, and a stall
    of a second lost hundreds of samples (551 in one CI). The one that left said so, and the killed
    one is found gone (its process): neither is waited for, and the run gives up on no recorder (had
    the word been lost, or the process not been checked, the run would have waited 5 s for it and
    given it up)."""
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.dds_profile import shallow_ports
    from oddchain_nodes.recorder_node import PORT_QUEUE_DEFAULT
    from sim_bridge.bridge_node import RECORDER_LAG_TICKS
    names = ('held', 'left', 'killed')
    work, (mcaps, errs) = tmp_path / 'work', _recorder_files(tmp_path, names)
    # 80 s: the three recorders slow the run (150 s took 51 s of wall-clock time here, the pause
    # began 5.3 s in: 2026-12-22), against the ~5 s the recorders' joining takes and the 4.5 s the
    # pause and the kill after it need; the run's wall-clock time is checked against them below.
    with running(work, 'truss', '--duration', '80') as (run, log, nodes):
        t_first = time.monotonic()                    # about when tick 0 was done
        procs = _start_recorders(mcaps, errs, left=['--duration', '2'])
        held = procs['held']
        try:
            # recording the states: the first chunk with some (1 s of messages) is in each file
            _wait_recording(lambda: _states_in(mcaps['held']) and _states_in(mcaps['killed']), procs, errs)
            time.sleep(0.5)
            paused_at = time.monotonic() - t_first
            os.kill(held.pid, signal.SIGSTOP)
            try:
                time.sleep(2.5)
            finally:
                os.kill(held.pid, signal.SIGCONT)
            # Killed after the pause: killed just before it, in 1 of 6 runs the stopped one lost 110-153
            # samples of every topic though the run kept within the lag (CI, 2026-12-22; the cause is not
            # known: the killed one's SHM port holds its senders' buffers until Fast DDS drops it).
            procs['killed'].kill()
            procs['killed'].wait()
            outs = {k: procs[k].communicate(timeout=300)[0] for k in ('held', 'left')}
            out, err = run.communicate(timeout=300)
        finally:
            reap(*procs.values())
    assert run.returncode == 0, err
    assert [procs[k].returncode for k in names] == [0, 0, -signal.SIGKILL], [errs[k].read_text()[-2000:] for k in names]
    s = json.loads(out)
    st, gone = json.loads(outs['held']), json.loads(outs['left'])
    # the pause, and the kill after it, were in the run (else this test says nothing: make the run longer)
    assert paused_at + 2.5 + 2.0 < s['wall_time_s'], (paused_at, s['wall_time_s'])
    assert gone['stopped_because'] == 'duration' and st['stopped_because'] == 'run ended', (gone, st)
    assert 0 < st['first_tick'] < st['last_tick'] == s['ticks'] == 8000, st
    # Its SHM ports are deep (a CI run lost 110-155 samples a topic here: 36 ticks of the backlog, ~512
    # samples, came in, what Fast DDS's default port holds; which port it had was not known then).
    ports = {int(p): b for p, b in st['shm_listen_ports'].items()}
    assert len(ports) == 2 and not shallow_ports(ports, PORT_QUEUE_DEFAULT), ports
    assert st['lost'] == 0 and st['missing_vs_ticks'] == 0, \
        ({t: v['lost'] for t, v in st['topics'].items() if v['lost']}, st['missing_by_topic'], s['recorder_waits'], ports)
    assert read_recording(mcaps['held']).count('/chain/state') == st['last_tick'] - st['first_tick'] + 1
    w = s['recorder_waits']
    name = {k: f'/oddchain/record_{procs[k].pid}' for k in names}
    assert sorted(w['recorders']) == sorted(name.values()), w
    # It never went on more than RECORDER_LAG_TICKS ahead of the stopped one (without the wait: ~1700
    # ticks). Whether it waited is not checked: in 2 of ~14 runs (2026-12-22) the run stood still
    # during the pause by itself (never more than 23-33 ticks ahead, no wait, nothing lost), as the
    # run's own held-up recorder test saw once in CI: a reader stopped at the moment it holds its SHM
    # port's lock holds every sender to that port (README, Recordings).
    assert w['max_ahead_ticks'] <= RECORDER_LAG_TICKS, w
    # The one that left is not among the gone (its leaving word once lost in a bridge that stood still
    # during the stop: topics.leaving_qos; the test below holds the bridge up to check it).
    assert w['gone'] == [name['killed']] and w['gave_up_on'] == [] and not w['gave_up'], w
    assert f"the recorder {name['killed']} is gone" in log.read_text()
    assert_no_leftovers(nodes + [p.pid for p in procs.values()])


@pytest.mark.integration
def test_a_recorder_that_leaves_while_the_bridge_is_held_up_is_not_taken_for_gone(tmp_path):
    """The bridge is stopped (SIGSTOP) for 1.5 s; meanwhile one of two ``oddchain record`` that joined a
    lockstep truss is Ctrl-C'd and says that it leaves, and the other goes on saying how far it has got
    (50 times a second). When the bridge goes on, the leaving word is read and acknowledged: the run
    does not find the recorder gone. Why the word has a topic of its own (on the progress topic this
    test lost it in 2 of 3 runs): topics.leaving_qos; why it is acknowledged in time:
    dds_profile.RECORDER_HEARTBEAT_S."""
    names = ('leaves', 'stays')
    work, (mcaps, errs) = tmp_path / 'work', _recorder_files(tmp_path, names)
    with running(work, 'truss', '--duration', '40') as (run, log, nodes):
        procs = _start_recorders(mcaps, errs)
        bridge = _pid_of(nodes, 'sim_bridge.bridge_node')
        try:
            _wait_recording(lambda: all(_states_in(f) for f in mcaps.values()), procs, errs)
            os.kill(bridge, signal.SIGSTOP)
            try:
                procs['leaves'].send_signal(signal.SIGINT)
                time.sleep(1.5)
            finally:
                os.kill(bridge, signal.SIGCONT)
            outs = {k: procs[k].communicate(timeout=300)[0] for k in names}
            out, err = run.communicate(timeout=300)
        finally:
            reap(*procs.values())
    assert run.returncode == 0, err
    assert [procs[k].returncode for k in names] == [0, 0], [errs[k].read_text()[-2000:] for k in names]
    left, stayed = json.loads(outs['leaves']), json.loads(outs['stays'])
    assert left['stopped_because'] == 'interrupted' and stayed['stopped_because'] == 'run ended', (left, stayed)
    w = json.loads(out)['recorder_waits']
    name = {k: f'/oddchain/record_{procs[k].pid}' for k in names}
    assert sorted(w['recorders']) == sorted(name.values()), w
    # a failure says whether the leaver had its word acknowledged, and what the run said of it
    assert w['gone'] == [] and w['gave_up_on'] == [], json.dumps(
        {'recorder_waits': w, 'leaver': {k: left.get(k) for k in ('leaving_acknowledged', 'leaving_ack_wait_s')},
         'run_said': [line for line in err.splitlines() if 'recorder' in line][-5:]})
    assert 'is gone' not in log.read_text()
    assert left['leaving_acknowledged'] is True and stayed['leaving_acknowledged'] is True, (left, stayed)
    assert_no_leftovers(nodes + [p.pid for p in procs.values()])


@pytest.mark.integration
def test_a_recorder_that_joins_a_realtime_run_stops_at_its_duration_or_at_ctrl_c_with_a_complete_file(tmp_path):
    """Two recorders join a realtime truss in turn: one stops after --duration, one at Ctrl-C (exit 0,
    as ros2 bag record). Both files are complete, with the run's metadata and states at ~100 Hz."""
    from oddchain_nodes.core.mcap_io import read_recording
    work = tmp_path / 'work'
    with running(work, 'truss', '--clock', 'realtime', '--duration', '600') as (run, _log, nodes):
        timed = oddchain('record', str(tmp_path / 'timed.mcap'), '--duration', '2', '--json', '--timeout', '20',
                         timeout=120)
        assert timed.returncode == 0, timed.stderr
        hand = subprocess.Popen([str(ROOT / 'oddchain'), 'record', str(tmp_path / 'hand.mcap'), '--timeout', '20'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: (tmp_path / 'hand.mcap').is_file() and (tmp_path / 'hand.mcap').stat().st_size > 20000, 60,
                 what='the second recorder to write')
        hand.send_signal(signal.SIGINT)
        h_out, h_err = hand.communicate(timeout=60)
        interrupt(run)
    assert hand.returncode == 0, h_err
    assert 'stopped: interrupted' in h_out and 'lost 0' in h_out, h_out
    st = json.loads(timed.stdout)
    assert st['stopped_because'] == 'duration' and st['stopped_after_s'] >= 2.0, st
    for name in ('timed', 'hand'):
        c = read_recording(tmp_path / f'{name}.mcap')
        assert c.complete and c.run_metadata()['clock'] == 'realtime', name
        stats = c.recording_stats()
        ticks = stats['last_tick'] - stats['first_tick'] + 1
        assert ticks > 50 and c.count('/chain/state') >= 0.95 * ticks, (name, stats)
    assert_no_leftovers(nodes)


def load_chain_b(name: str) -> float:
    from oddchain_nodes.core.scenario import load
    return load(name).chain.mean_b


# ------------------------------------------------------------------ external vertices
def _assert_as_local(work, name: str, **overrides) -> None:
    """The DDS run in ``work`` has the trajectory of the local run of ``name`` with ``overrides``, to 1e-9 rad."""
    from oddchain_nodes.core.local_run import run_local
    from oddchain_nodes.core.scenario import load
    local = np.array(run_local(load(name, {k: str(v) for k, v in overrides.items()})).recording.dtheta)
    dth = np.load(work / 'result.json.npz')['dtheta']
    assert dth.shape == local.shape and np.max(np.abs(dth - local)) < 1e-9


def _start_waiting_run(work, *run_args):
    """``oddchain run RUN_ARGS --json --work-dir WORK`` whose launched nodes are up (tick 0 waits for
    the external vertices): (the process, its node pids)."""
    run = subprocess.Popen([str(ROOT / 'oddchain'), 'run', *run_args, '--json', '--work-dir', str(work)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = work / 'logs' / 'chain_bridge.log'
    wait_for(lambda: log.is_file() and 'tick 0 waits for' in log.read_text() or run.poll() is not None, 120,
             what='the bridge to wait for the external vertices')
    return run, children(run.pid)


@pytest.mark.integration
def test_a_vertex_left_out_of_the_launch_runs_from_another_terminal_and_the_run_is_the_local_one(tmp_path):
    """``run --external-vertices 2`` starts all but vertex 2 and waits for it; a vertex the run starts
    itself is refused to ``oddchain vertex``; ``oddchain vertex 2``, started after the launched vertices'
    own 10 s wait for their links has passed, joins, the lockstep run equals the local run to 1e-9 rad,
    and the vertex ends by itself with the run."""
    work = tmp_path / 'work'
    run, nodes = _start_waiting_run(work, 'truss', '--duration', '10', '--external-vertices', '2')
    try:
        assert run.poll() is None, run.communicate()
        assert '/chain/v02' not in ' '.join(p.name for p in (work / 'logs').iterdir())
        r = oddchain('vertex', '1', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and 'vertex 1 is not allowed: the run on ROS_DOMAIN_ID=' in r.stderr, r.stderr
        time.sleep(11.0)                     # past VertexNode.join's own default wait: the run gives them more
        vx = subprocess.Popen([str(ROOT / 'oddchain'), 'vertex', '2', '--timeout', '20'],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: children(vx.pid) or vx.poll() is not None, 60, what='the vertex process')
        nodes += children(vx.pid)
        out, err = run.communicate(timeout=300)
        v_out, v_err = vx.communicate(timeout=60)
    finally:
        reap(run, locals().get('vx'))
    assert run.returncode == 0, err
    assert 'tick 0 waits (at most 300 s) for the external vertices /chain/v02' in err, err
    assert vx.returncode == 0, v_err
    assert 'the bridge has gone (the run has ended) after 1000 commands' in v_err, v_err
    s = json.loads(out)
    assert s['processes'] == 4 and s['tick_timeouts'] == 0, s
    _assert_as_local(work, 'truss', duration=10)
    assert_no_leftovers(nodes)


#: Resends a 1000-tick lockstep run may need from the transport alone (its docstring).
OCCASIONAL_RESENDS = 3


@pytest.mark.integration
def test_a_node_of_ones_own_in_plain_rclpy_takes_a_vertexs_place(tmp_path):
    """The README's example of a vertex of one's own (``oddchain_nodes/examples/own_vertex.py``: plain
    rclpy and oddchain_msgs, nothing else of ours) as vertex 2 of a lockstep truss: the run equals the
    local run to 1e-9 rad, and the node ends by itself when the run does.

    Resends: answering a reading sent again is part of the contract, and the transport needs one now
    and then whoever runs vertex 2 (2026-12-25, this run 8 times each way: the stock `oddchain vertex 2`
    needed one at tick 747 in one run, the example none; the test had failed twice on one). So the
    test allows OCCASIONAL_RESENDS of the 1000 ticks; an example that leaned on them (an answer lost
    at every tick) would need hundreds."""
    work = tmp_path / 'work'
    run, nodes = _start_waiting_run(work, 'truss', '--duration', '10', '--external-vertices', '2')
    own = subprocess.Popen([str(ROOT / 'tools' / 'in-env'), 'python', '-m', 'oddchain_nodes.examples.own_vertex', '2', '4',
                            '--ros-args', '-p', 'ko:=0.006'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = run.communicate(timeout=300)
        o_out, o_err = own.communicate(timeout=60)
    finally:
        reap(run, own)
    assert run.returncode == 0, err
    assert own.returncode == 0, o_err
    s = json.loads(out)
    resent = [ln for ln in (work / 'logs' / 'chain_bridge.log').read_text().splitlines() if 'sent again' in ln]
    assert s['tick_timeouts'] == 0 and s['tick_resends'] <= OCCASIONAL_RESENDS, \
        ({k: s[k] for k in ('tick_timeouts', 'tick_resends')}, resent)
    _assert_as_local(work, 'truss', duration=10)
    assert_no_leftovers(nodes)


@pytest.mark.integration
def test_an_external_vertex_can_have_its_own_gain_a_defect_in_the_chain(tmp_path):
    """``oddchain vertex 2 --set ko=0``: vertex 2 alone without its odd torque (a dead motor), the rest as
    the run says; the lockstep run equals the local run with vertex 2's motor disabled, to 1e-9 rad.
    A key that is the run's, not the vertex's, is refused."""
    work = tmp_path / 'work'
    run, nodes = _start_waiting_run(work, 'truss', '--duration', '5', '--external-vertices', '2')
    try:
        r = oddchain('vertex', '2', '--set', 'strain=0.1', '--timeout', '20', timeout=120)
        assert r.returncode == 1 and '--set strain is not allowed here' in r.stderr, r.stderr
        vx = subprocess.Popen([str(ROOT / 'oddchain'), 'vertex', '2', '--set', 'ko=0', '--timeout', '20'],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = run.communicate(timeout=300)
        _v_out, v_err = vx.communicate(timeout=60)
    finally:
        reap(run, locals().get('vx'))
    assert run.returncode == 0 and vx.returncode == 0, (err, v_err)
    assert 'with ko=0 for it alone' in v_err, v_err
    tq = np.load(work / 'result.json.npz')['torques']
    assert np.all(tq[:, 2] == 0) and np.any(tq[:, 1] != 0)
    _assert_as_local(work, 'truss', duration=5, disabled_vertices=[2])
    assert_no_leftovers(nodes)


def test_external_vertices_that_cannot_be_left_out_are_refused_before_anything_starts():
    for args, says in ((['truss', '--external-vertices', '9'], 'vertex 9 is not allowed: the chain has vertices 0 to 3'),
                       (['crawler', '--external-vertices', '0'], 'vertex 0 is not allowed: it has no hinge'),
                       (['truss', '--external-vertices', 'two'], "--external-vertices = 'two' is not allowed"),
                       (['truss', '--external-vertices', '2', '--transport', 'local'],
                        "is not allowed with --transport local"),
                       (['truss', '--external-vertices', '2', '--external-wait', '0'], '--external-wait = 0.0 is not allowed')):
        r = oddchain('run', *args, timeout=120)
        assert r.returncode == 1 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
