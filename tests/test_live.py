"""Talking to a running emulation from a second process: ``oddchain topic | node | param | kick``
(oddchain_nodes/live.py), over real DDS, against a real run; and their pure half
(core/introspect.py)."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers, children, oddchain, wait_for
from oddchain_nodes.core.introspect import message_to_dict, parse_value, rate_stats, to_yaml_block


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


def test_rate_from_receipt_times():
    s = rate_stats([0.0, 0.01, 0.02, 0.04], 1.0)
    assert s['count'] == 4 and s['rate_hz'] == pytest.approx(1 / (0.04 / 3))
    assert s['min_s'] == pytest.approx(0.01) and s['max_s'] == pytest.approx(0.02)
    one = rate_stats([5.0], 1.0)
    assert one['rate_hz'] == 0.0 and math.isnan(one['min_s'])


# ------------------------------------------------------------------ without a run
def test_with_no_run_each_command_says_so_in_one_line_and_exits_1():
    for args, says in ((['kick', '1', '--dy', '0.003', '--timeout', '0.5'], 'no bridge serves /chain/kick'),
                       (['node', 'list', '--timeout', '0.5'], 'no node on ROS_DOMAIN_ID='),
                       (['topic', 'echo', '/chain/state', '--timeout', '0.5'], 'no publisher of /chain/state'),
                       (['param', 'get', '/chain/v01', 'ko', '--timeout', '0.5'], 'node /chain/v01 has no parameter services')):
        r = oddchain(*args, timeout=60)
        assert r.returncode == 1, (args, r.stderr)
        assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
    for args in (['kick', '-1'], ['topic', 'hz', '/x', '--window', '0'], ['topic', 'echo', '/x', '--count', '-2'],
                 ['node', 'list', '--timeout', '0'], ['kick', '1', '--mode', 'push']):
        r = oddchain(*args, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert 'is not allowed' in r.stderr or 'invalid choice' in r.stderr, (args, r.stderr)


# ------------------------------------------------------------------ against a run
@pytest.mark.integration
def test_a_running_emulation_is_listed_echoed_measured_reset_and_kicked_from_outside(tmp_path):
    """A realtime truss over DDS; from other processes: its nodes and topics listed, its state echoed
    and its rate measured, vertex 1's ko read and set to 0 live (its motor stops; the others go on),
    a bad value and a fixed parameter refused, vertex 1 kicked once (counted by the bridge) and a
    kick of a vertex that does not exist refused. Then Ctrl-C: the run keeps what it did."""
    work = tmp_path / 'work'
    run = subprocess.Popen([str(ROOT / 'oddchain'), 'run', 'truss', '--clock', 'realtime', '--duration', '600',
                            '--json', '--work-dir', str(work)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = work / 'logs' / 'chain_bridge.log'
        wait_for(lambda: log.is_file() and 'first tick done' in log.read_text(), 120, what='the first tick')
        nodes = children(run.pid)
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
        assert topics['/chain/v01/angle']['publishers'] == 1 and topics['/chain/v01/angle']['subscribers'] == 2
        states = [json.loads(line) for line in got['echo'][0].splitlines()]
        assert len(states) == 3 and len(states[0]['x']) == 4
        assert states[0]['tick'] < states[1]['tick'] < states[2]['tick']
        hz = json.loads(got['hz'][0])
        assert hz['count'] >= 2 and hz['rate_hz'] > 0 and hz['type'] == 'oddchain_msgs/msg/ChainState'
        assert json.loads(got['ko'][0]) == pytest.approx(0.006)          # the truss scenario's ko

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
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 130, err
    s = json.loads(out)
    assert s['kicks'] == 1 and s['interrupted'] == 'SIGINT'
    tq = np.load(work / 'result.json.npz')['torques']
    on = np.flatnonzero(tq[:, 1])
    assert on.size > 50, 'vertex 1 commanded before its ko was set to 0'
    off = int(on[-1]) + 1
    assert len(tq) - off >= 50, (off, len(tq))            # ... and nothing from then to the end,
    assert np.all(np.count_nonzero(tq[off:, [0, 2, 3]], axis=0) > 0.9 * (len(tq) - off))   # the others on
    assert_no_leftovers(nodes)
