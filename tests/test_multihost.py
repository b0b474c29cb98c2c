"""The chain split over two "hosts": network namespaces joined by a veth link, made and removed here
(``oddchain_nodes.netns``).

Host A runs the launcher, the bridge and vertices 0-1; host B runs vertices 2-3; discovery stays
LOCALHOST plus the two link addresses as static peers, so nothing is sent to any other address. What
goes between the namespaces crosses the veth (UDPv4; within one, the processes talk SHM). The lockstep trajectory
must equal the one-host (local) run, and the veth counters must show the traffic crossed the link.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import assert_no_leftovers
from oddchain_nodes import netns
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load

pytestmark = [pytest.mark.integration, pytest.mark.skipif(bool(netns.available()), reason=netns.available())]
LOCKSTEP_ANGLE_TOL = 1e-9


SPLIT_RUN_S = 3.0


def _assert_equals_one_host(out: dict) -> None:
    """The split run went through (every tick, no timeout) and its trajectory is the local run's."""
    assert out.get('exit_code') is None and out['launcher_exit_code'] == 0 and not out.get('error'), out.get('error')
    assert out['ticks'] == 300 and out['tick_timeouts'] == 0, out
    local = run_local(load('truss', {'duration': repr(SPLIT_RUN_S)}))
    dtheta = np.load(out['trajectory_npz'])['dtheta']
    assert np.max(np.abs(dtheta - np.array(local.recording.dtheta))) < LOCKSTEP_ANGLE_TOL
    assert_no_leftovers(out['pids'].values())


def test_chain_split_over_two_namespaces_equals_one_host():
    with netns.two_hosts() as hosts:
        before = netns.link_counts(hosts)['rx_bytes_b']
        out = netns.split_truss(hosts, SPLIT_RUN_S, timeout=240)
        crossed = netns.link_counts(hosts)['rx_bytes_b'] - before
    _assert_equals_one_host(out)
    assert crossed > 100_000, crossed            # 300 ticks of encoders, angles, torques over the link


def test_a_lockstep_run_over_a_link_that_drops_packets_still_equals_one_host():
    """The same split run over a veth shaped to drop what overflows a burst (``netns.LOSSY``, as
    ``bench link`` shapes it: ~40 % of the link's packets): reliable delivery, the bridge's tick
    resends and the writers' 0.1 s heartbeat (MULTIHOST_HEARTBEAT_S) bring every tick's samples
    through, so no vertex times out and the trajectory is still the one-host one."""
    with netns.two_hosts() as hosts:
        netns.shape(hosts, **netns.LOSSY)
        out = netns.split_truss(hosts, SPLIT_RUN_S, timeout=240)
        counts = netns.link_counts(hosts)
    assert counts['dropped_packets'] > 100, counts          # the link really lost packets
    assert not out.get('absent_vertices'), out
    _assert_equals_one_host(out)
