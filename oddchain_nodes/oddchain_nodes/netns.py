"""Two "hosts" on this machine: network namespaces joined by a veth link, made and removed here, and
a lockstep truss split over them (the bridge and vertices 0-1 on host A, vertices 2-3 on host B).

Discovery stays LOCALHOST plus the two link addresses as static peers, so nothing is sent to any
other address, and ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` is set. The samples between the namespaces
cross the veth (its counters; a shaped veth slows the ticks): Fast DDS does not take them for one
host. Within a namespace the processes still talk shared memory: under LOCALHOST discovery
rmw_fastrtps adds an SHM transport whatever that variable says (README, Faults). Used by
``tests/test_multihost.py`` (the split run equals the one-host run) and ``oddchain bench link``
(the same run over a link shaped to drop packets, at two writer heartbeat periods). Needs root and
iproute2; the link can be shaped with a token bucket (``tc qdisc ... tbf``: the qdiscs this kernel
has; it drops what overflows a burst, where a lab network drops at random).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

ROOT = Path(__file__).resolve().parents[2]


def available() -> str:
    """'' where namespaces can be made here, else why not."""
    if os.geteuid() != 0:
        return 'network namespaces need root'
    if shutil.which('ip') is None:
        return 'network namespaces need iproute2 (ip)'
    return ''


def _ip(*args: str) -> str:
    return subprocess.run(['ip', *args], check=True, capture_output=True, text=True).stdout


@dataclass(frozen=True)
class Hosts:
    a: str                 # namespace of host A (launcher, bridge, vertices 0-1)
    b: str                 # namespace of host B (vertices 2-3)
    ips: tuple[str, str]   # the link addresses of A and B
    dev_a: str
    dev_b: str

    def env(self, **extra: str) -> dict[str, str]:
        """The environment of a run over the link: UDPv4 only, discovery LOCALHOST plus the two peers."""
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_STATIC_PEERS=';'.join(self.ips),
                   FASTDDS_BUILTIN_TRANSPORTS='UDPv4', **extra)
        env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)      # each process writes its own
        return env


@contextmanager
def two_hosts(tag: Optional[str] = None) -> Iterator[Hosts]:
    """Two namespaces joined by a veth pair, their loopbacks and link up; removed on the way out (and
    checked gone)."""
    why = available()
    if why:
        raise RuntimeError(why)
    tag = tag or f'oc{os.getpid() % 100000}'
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
        yield Hosts(a, b, (f'{net}.1', f'{net}.2'), f'{a}0', f'{b}0')
    finally:
        for ns in (a, b):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout.split()
        if a in left or b in left:
            raise RuntimeError(f'network namespaces {a}, {b} left behind: {left}')


def _tc(ns: str, *args: str) -> str:
    return subprocess.run(['ip', 'netns', 'exec', ns, 'tc', *args], check=True, capture_output=True, text=True).stdout


#: A token bucket that drops what overflows a burst of ~one packet (``tc ... tbf``): 30-45 % of the
#: link's packets in a 10 s lockstep truss (2026-12-22), most of them in the discovery bursts and
#: the resent ones. This kernel has no netem to drop at random.
LOSSY = {'rate': '2mbit', 'burst': '1600', 'latency': '1ms'}


def shape(hosts: Hosts, rate: str, burst: str, latency: str) -> None:
    """A token bucket on both ends of the link (``tc qdisc add ... tbf``): ``rate`` (e.g. '2mbit'),
    ``burst`` bytes, packets queued longer than ``latency`` dropped."""
    for ns, dev in ((hosts.a, hosts.dev_a), (hosts.b, hosts.dev_b)):
        _tc(ns, 'qdisc', 'add', 'dev', dev, 'root', 'tbf', 'rate', rate, 'burst', burst, 'latency', latency)


def _stat(ns: str, dev: str, name: str) -> int:
    return int(subprocess.run(['ip', 'netns', 'exec', ns, 'cat', f'/sys/class/net/{dev}/statistics/{name}'],
                              capture_output=True, text=True, check=True).stdout)


def link_counts(hosts: Hosts) -> dict[str, int]:
    """Packets the link's two ends sent, packets their qdiscs dropped (``tc -s qdisc``; 0 unshaped),
    and the bytes host B received."""
    dropped = 0
    for ns, dev in ((hosts.a, hosts.dev_a), (hosts.b, hosts.dev_b)):
        m = re.search(r'\(dropped (\d+)', _tc(ns, '-s', 'qdisc', 'show', 'dev', dev))
        dropped += int(m.group(1)) if m else 0
    sent = _stat(hosts.a, hosts.dev_a, 'tx_packets') + _stat(hosts.b, hosts.dev_b, 'tx_packets')
    return {'sent_packets': sent, 'dropped_packets': dropped, 'rx_bytes_b': _stat(hosts.b, hosts.dev_b, 'rx_bytes')}


_SPLIT_RUN = """
import json, sys
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds
ov = {'duration': sys.argv[2]}
out = run_dds(load('truss', ov), ov, clock='lockstep', netns={2: sys.argv[1], 3: sys.argv[1]},
              say=lambda s: None)
out.pop('launcher_events', None)
print(json.dumps(out))
"""


def split_truss(hosts: Hosts, duration: float, timeout: float = 400, **env: str) -> dict:
    """A lockstep truss of ``duration`` s run from host A with vertices 2-3 on host B: the run's JSON
    summary (``run_dds``), or {'error': ..., 'exit_code': ...} where the run failed."""
    r = subprocess.run(['ip', 'netns', 'exec', hosts.a, sys.executable, '-c', _SPLIT_RUN, hosts.b, repr(duration)],
                       capture_output=True, text=True, env=hosts.env(**env), timeout=timeout, cwd=ROOT)
    if r.returncode != 0 or not r.stdout.strip():
        return {'error': r.stderr[-2000:], 'exit_code': r.returncode}
    return json.loads(r.stdout.strip().splitlines()[-1])
