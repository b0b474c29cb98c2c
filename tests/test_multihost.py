"""The chain split over two "hosts": network namespaces joined by a veth link, made and removed here.

Host A runs the launcher, the bridge and vertices 0-1; host B runs vertices 2-3. Fast DDS is forced
onto UDPv4 (no shared memory, which would bypass the link), discovery stays LOCALHOST plus the two
link addresses as static peers, so nothing is sent to any other address. The lockstep trajectory
must equal the one-host (local) run, and the veth counters must show the traffic crossed the link.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                 reason='network namespaces need root and iproute2')]
LOCKSTEP_ANGLE_TOL = 1e-9


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True)


@pytest.fixture
def two_hosts():
    tag = f'oc{os.getpid() % 100000}'
    a, b = f'{tag}a', f'{tag}b'
    net = f'10.231.{os.getpid() % 250}'
    try:
        _ip('netns', 'add', a)
        _ip('netns', 'add', b)
        _ip('link', 'add', f'{a}0', 'type', 'veth', 'peer', 'name', f'{b}0')
        _ip('link', 'set', f'{a}0', 'netns', a)
        _ip('link', 'set', f'{b}0', 'netns', b)
        _ip('-n', a, 'addr', 'add', f'{net}.1/24', 'dev', f'{a}0')
        _ip('-n', b, 'addr', 'add', f'{net}.2/24', 'dev', f'{b}0')
        for ns, dev in ((a, f'{a}0'), (b, f'{b}0')):
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'link', 'set', dev, 'up')
        yield {'a': a, 'b': b, 'ips': [f'{net}.1', f'{net}.2'], 'dev_b': f'{b}0'}
    finally:
        for ns in (a, b):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        assert a not in left and b not in left


RUN_ON_HOST_A = """
import json, sys
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds
ov = {'duration': '3.0'}
out = run_dds(load('truss', ov), ov, clock='lockstep', netns={2: sys.argv[1], 3: sys.argv[1]},
              say=lambda s: None)
out.pop('launcher_events', None)
print(json.dumps(out))
"""


def _rx_bytes(ns: str, dev: str) -> int:
    r = subprocess.run(['ip', 'netns', 'exec', ns, 'cat', f'/sys/class/net/{dev}/statistics/rx_bytes'],
                       capture_output=True, text=True, check=True)
    return int(r.stdout)


def test_chain_split_over_two_namespaces_equals_one_host(two_hosts):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_STATIC_PEERS=';'.join(two_hosts['ips']), FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    before = _rx_bytes(two_hosts['b'], two_hosts['dev_b'])
    r = subprocess.run(['ip', 'netns', 'exec', two_hosts['a'], sys.executable, '-c', RUN_ON_HOST_A, two_hosts['b']],
                       capture_output=True, text=True, env=env, timeout=240, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['ticks'] == 300 and out['tick_timeouts'] == 0
    crossed = _rx_bytes(two_hosts['b'], two_hosts['dev_b']) - before
    assert crossed > 100_000, crossed            # 300 ticks of encoders, angles, torques over the link
    local = run_local(load('truss', {'duration': '3.0'}))
    dtheta = np.load(out['trajectory_npz'])['dtheta']
    assert np.max(np.abs(dtheta - np.array(local.recording.dtheta))) < LOCKSTEP_ANGLE_TOL
    assert_no_leftovers(out['pids'].values())
