"""Fast DDS XML profiles for the processes that carry a run's whole message load (recorder, load generator).

Fast DDS moves samples between processes on one host through its shared-memory (SHM) transport:

* the *sender* allocates each sample's buffer in its own segment (default 512 KiB) and keeps it
  until every receiver has read it;
* the *receiver* gets a descriptor of the buffer in its listening port, a queue of
  ``port_queue_capacity`` descriptors (default 512).

A best-effort sample is dropped when the receiver's port is full, and its buffer is reclaimed when
the sender's segment runs out. At the N = 22 realtime load times 10 (67 500 msg/s) the recorder's
port fills in under 10 ms of delay, and the load generator, one process that sends what 24 processes
send in a run, runs out of its one default segment. Measured (2-core VM, best-effort recorder):
8-15 % of the samples lost with the defaults, none with a 65 536-descriptor port on the recorder and
24 default segments' worth on the generator.

:func:`use_profile` writes such a profile to a temporary file and points
``FASTDDS_DEFAULT_PROFILES_FILE`` at it before ``rclpy.init``. The transports are set only on a
single host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, and neither ``FASTDDS_BUILTIN_TRANSPORTS``
nor ``ROS_STATIC_PEERS`` set): SHM plus UDPv4 bound to 127.0.0.1, so discovery stays on this host.
Elsewhere (a multi-host run) only the reader settings apply and Fast DDS keeps its own transports.
A profiles file the user set is left alone.

Fast DDS keeps a listening port in ``/dev/shm/fastdds_port<P>``; a process killed with SIGKILL
leaves it behind, and the next process that listens on port P reuses it *with its old capacity*
(measured: a 10x recorder run on domain 0, whose ports a killed run had left, lost 7 % of its
samples; the same run on an unused domain lost none). :func:`fresh_domain_id` finds a domain none
of whose ports exists, for a closed experiment such as the recorder bench.
"""
from __future__ import annotations

import atexit
import os
import tempfile
from pathlib import Path

#: Fast DDS's default SHM segment size [bytes].
DEFAULT_SEGMENT_BYTES = 512 * 1024

_HEAD = ('<?xml version="1.0" encoding="UTF-8" ?>\n'
         '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n')


def single_host() -> bool:
    """True where this process's DDS traffic is meant to stay on this host."""
    env = os.environ
    return (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') == 'LOCALHOST'
            and not env.get('FASTDDS_BUILTIN_TRANSPORTS') and not env.get('ROS_STATIC_PEERS'))


SHM_DIR = Path('/dev/shm')


def port_domain(port: int) -> int:
    """The ROS domain of an RTPS port: domain d's ports are 7400 + 250 d + [0, 250)."""
    return (port - 7400) // 250


def fastdds_ports(shm_dir: Path = SHM_DIR) -> dict[int, Path]:
    """Fast DDS SHM listening ports present in ``shm_dir`` (in use or left by a killed process): port -> file."""
    out = {}
    if shm_dir.is_dir():
        for f in shm_dir.glob('fastdds_port*'):
            digits = f.name[len('fastdds_port'):]
            if digits.isdigit():
                out[int(digits)] = f
    return out


def fresh_domain_id(first: int = 160, last: int = 230, shm_dir: Path = SHM_DIR) -> int:
    """A ROS domain in [first, last] with no Fast DDS port of its own in ``shm_dir`` (none in use, none stale)."""
    taken = {port_domain(p) for p in fastdds_ports(shm_dir)}
    for d in range(first, last + 1):
        if d not in taken:
            return d
    raise RuntimeError(f'no ROS domain in {first}..{last} without Fast DDS ports in {shm_dir}: '
                       'remove stale ones with `fastdds shm clean`')


def profile_xml(port_queue_capacity: int = 0, segment_bytes: int = 0, reader_data_sharing: bool = True,
                transports: bool = True) -> str:
    """The profiles document: a default participant with a sized SHM transport (where ``transports``
    and either size is set) and, without ``reader_data_sharing``, default readers without data sharing."""
    if port_queue_capacity < 0 or segment_bytes < 0:
        raise ValueError(f'port_queue_capacity = {port_queue_capacity}, segment_bytes = {segment_bytes}: '
                         'must be >= 0 (0: Fast DDS default)')
    body = ''
    if transports and (port_queue_capacity or segment_bytes):
        shm = ''.join([f'<segment_size>{segment_bytes}</segment_size>' if segment_bytes else '',
                       f'<port_queue_capacity>{port_queue_capacity}</port_queue_capacity>'
                       if port_queue_capacity else ''])
        body += ('  <transport_descriptors>\n'
                 f'    <transport_descriptor><transport_id>oddchain_shm</transport_id><type>SHM</type>{shm}'
                 '</transport_descriptor>\n'
                 '    <transport_descriptor><transport_id>oddchain_udp_lo</transport_id><type>UDPv4</type>'
                 '<interfaces><allowlist><interface name="127.0.0.1"/></allowlist></interfaces>'
                 '</transport_descriptor>\n'
                 '  </transport_descriptors>\n'
                 '  <participant profile_name="oddchain_participant" is_default_profile="true"><rtps>\n'
                 '    <userTransports><transport_id>oddchain_shm</transport_id>'
                 '<transport_id>oddchain_udp_lo</transport_id></userTransports>\n'
                 '    <useBuiltinTransports>false</useBuiltinTransports>\n'
                 '  </rtps></participant>\n')
    if not reader_data_sharing:
        body += ('  <data_reader profile_name="oddchain_reader" is_default_profile="true">\n'
                 '    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>\n'
                 '  </data_reader>\n')
    return _HEAD + body + '</profiles>\n'


def use_profile(port_queue_capacity: int = 0, segment_bytes: int = 0, reader_data_sharing: bool = True) -> str:
    """Write the profile and set ``FASTDDS_DEFAULT_PROFILES_FILE`` (call before ``rclpy.init``).

    Returns the file's path, or '' where the user already set a profiles file."""
    if os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE'):
        return ''
    xml = profile_xml(port_queue_capacity, segment_bytes, reader_data_sharing, transports=single_host())
    fd, path = tempfile.mkstemp(prefix='oddchain-fastdds-', suffix='.xml')
    with os.fdopen(fd, 'w') as fh:
        fh.write(xml)
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = path
    atexit.register(lambda: os.path.exists(path) and os.unlink(path))
    return path
