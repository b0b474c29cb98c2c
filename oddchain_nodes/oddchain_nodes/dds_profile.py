"""Fast DDS XML profiles: the SHM sizes of the processes that carry a run's whole message load
(recorder, load generator, camera, replay), the reliable writers' heartbeat period of a process of a
run over several hosts (MULTIHOST_HEARTBEAT_S: how soon a lost sample is sent again), the first
announcements of a run's processes (INITIAL_ANNOUNCEMENTS: more than Fast DDS's, so that they find
each other at start-up without waiting for a periodic one) and, where asked for, every process's
announcement period (ANNOUNCEMENT_S: how fast a process that joins a running run finds its
participants).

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

A receiver held up for seconds (the recorder stopped, or starved on a loaded machine) leaves the
senders' buffers in their segments: every run's bridge and vertices (a recorder can join a run that
was started without one) therefore get segments that hold the recorder's health-check window of
what they send (:func:`segment_for`, set by
``dds_run.use_sender_segments`` through ``$ODDCHAIN_SHM_SEGMENT_BYTES``, read by
``node_main.run_node``).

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
of whose ports exists, for a closed experiment such as the recorder bench, and
:func:`remove_stale_shm` (``./oddchain clean-shm``, and the test session when it ends) removes the
ports and segments that no process uses any more, and :func:`remove_stale_ports` such ports as a run
or a recorder starts. The profile files carry their process's id in
their name (``oddchain-fastdds-<pid>-*.xml``): a process removes its own at exit, and
:func:`remove_stale_profiles` (also run by ``clean-shm``) removes those whose process is gone
(SIGKILL skips the exit handler).
"""
from __future__ import annotations

import atexit
import fcntl
import os
import re
import tempfile
import time
from pathlib import Path

#: Fast DDS's default SHM segment size [bytes].
DEFAULT_SEGMENT_BYTES = 512 * 1024
#: Fast DDS's default SHM port queue [descriptors] (``port_queue_capacity`` 0 in our profiles).
DEFAULT_PORT_QUEUE = 512
#: Publishing processes of an N = 22 run (bridge, 22 vertices, tracker): one process that sends what
#: they all send (the load generator, a replay) gets their default segments.
RUN_PUBLISHING_PROCESSES = 24
RUN_SEGMENT_BYTES = RUN_PUBLISHING_PROCESSES * DEFAULT_SEGMENT_BYTES
#: The camera's segment: 32 frames of 2 Mpx (camera_node explains the size).
IMAGE_SEGMENT_BYTES = 64 * 1024 * 1024

#: Fast DDS's XTypes type propagation in every profile of ours (the participant property
#: ``fastdds.type_propagation``): 'disabled'. The participant then has no TypeLookup service threads
#: (``dds.tls.replies``, ``dds.tls.request``) and announces no type information; its endpoints match
#: others by type name, as ROS 2 types are named alike in every process, and a participant with Fast
#: DDS's defaults (a node of one's own in plain rclpy) still matches ours (tested). Those threads
#: crashed processes here: 3 of the 7 segfaults and protection faults of our processes in dmesg on
#: 2026-12-24 were in ``dds.tls.replies`` (``TypeLookupManager::notify_callbacks`` +115 and +211,
#: ``pthread_mutex_lock``), as on 2026-12-13 (README, Known gaps).
TYPE_PROPAGATION = 'disabled'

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


#: A Fast DDS SHM object: a segment (``fastdds_`` + 16 characters) or a port (``fastdds_port<P>``), with its
#: lock files (``_el``, ``_sl``: flock-held while the owner lives) and, for a port, its mutex.
_SHM_OBJECT = re.compile(r'(?:sem\.)?(fastdds_(?:port\d{1,5}|[0-9a-z]{16}))(?:_el|_sl|_mutex)?')


def _mapped_shm_files(shm_dir: Path) -> set[str]:
    """Names of the files in ``shm_dir`` that some process we can inspect has mapped."""
    prefix = str(shm_dir).rstrip('/') + '/'
    names = set()
    for maps in Path('/proc').glob('[0-9]*/maps'):
        try:
            text = maps.read_text()
        except OSError:                       # gone, or not ours to read
            continue
        for line in text.splitlines():
            i = line.find(prefix)
            if i >= 0:
                names.add(line[i + len(prefix):].split(' ')[0])
    return names


def _lock_held(path: Path) -> bool:
    """Whether a process holds the flock of ``path`` (a port's or segment's lock file): probed with a
    lock of our own, taken and let go at once. Opened read-only, so that a file removed since it was
    listed is not made again (it was opened for appending: an empty lock file of a port that had
    gone); such a file counts as held, and its port or segment is left alone."""
    try:
        with open(path, 'rb') as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fh, fcntl.LOCK_UN)
        return False
    except OSError:
        return True


#: [bytes] a Fast DDS SHM port's file per descriptor of its queue, at least: measured 1 352 880 bytes
#: for 65 536 descriptors (20.6) and 52 400 for the default 512 (102, with the port's fixed part).
PORT_BYTES_PER_DESCRIPTOR = 20


def listening_ports(pid: int | None = None, shm_dir: Path = SHM_DIR) -> dict[int, int]:
    """The SHM ports process ``pid`` (default: this one) listens on, port -> its file's size [bytes]:
    those whose ``_el`` lock file it holds (``/proc/locks``). Every participant here listens on two:
    one in its domain's range and one from 7000 up, shared by all domains."""
    pid = os.getpid() if pid is None else int(pid)
    held = set()
    try:
        for line in Path('/proc/locks').read_text().splitlines():
            f = line.split()
            if len(f) > 5 and f[1] == 'FLOCK' and f[4] == str(pid):
                held.add(int(f[5].rsplit(':', 1)[1]))
    except (OSError, ValueError):
        return {}
    out = {}
    for port, f in fastdds_ports(shm_dir).items():
        try:
            if f.with_name(f.name + '_el').stat().st_ino in held:
                out[port] = f.stat().st_size
        except OSError:                       # gone meanwhile
            continue
    return out


def shallow_ports(ports: dict[int, int], capacity: int) -> list[int]:
    """The ports of :func:`listening_ports` too small to hold ``capacity`` descriptors."""
    return sorted(p for p, size in ports.items() if size < PORT_BYTES_PER_DESCRIPTOR * capacity)


def stale_shm_files(shm_dir: Path = SHM_DIR, ports_only: bool = False, min_age_s: float = 0.0) -> list[Path]:
    """The Fast DDS SHM files in ``shm_dir`` that no process uses: for each port or segment, all its
    files, when none of them is mapped by a process and none of its lock files is held. Processes
    killed with SIGKILL leave such files behind (a port's capacity is then reused, see above).
    ``ports_only``: only ports; ``min_age_s``: only objects all of whose files were made (ctime) that
    long ago, so that a port a process is creating this moment (not yet mapped or locked) is left alone."""
    if not shm_dir.is_dir():
        return []
    groups: dict[str, list[Path]] = {}
    for f in shm_dir.iterdir():
        m = _SHM_OBJECT.fullmatch(f.name)
        if m and (m.group(1).startswith('fastdds_port') or not ports_only):
            groups.setdefault(m.group(1), []).append(f)
    mapped = _mapped_shm_files(shm_dir)
    newest = time.time() - min_age_s
    stale = []
    for files in groups.values():
        if any(f.name in mapped for f in files):
            continue
        if any(f.name.endswith(('_el', '_sl')) and _lock_held(f) for f in files):
            continue
        try:
            if min_age_s > 0 and max(f.stat().st_ctime for f in files) > newest:
                continue
        except FileNotFoundError:           # removed meanwhile
            continue
        stale += files
    return sorted(stale)


#: [s] how old a port that no process uses must be before a run or a recorder removes it as it starts
#: (:func:`remove_stale_ports`).
STALE_PORT_MIN_AGE_S = 2.0


def remove_stale_ports(shm_dir: Path = SHM_DIR) -> dict:
    """Remove the SHM ports that no process uses (:func:`stale_shm_files`, ports only, at least
    :data:`STALE_PORT_MIN_AGE_S` old): done by a run before its processes start and by a recorder
    before its participant, so that none of them listens on a port a killed process left. Only on
    one host (:func:`single_host`: our SHM profile); elsewhere nothing is removed (``files`` 0).

    Such a port is not always made anew (2026-12-22): after the tests that SIGKILL a vertex of a run
    (tests/test_dds_faults.py, whose runs have Fast DDS's default ports), a recorder that joined a run
    on the same domain listened on ports 7000 and 20911 of 52 400 bytes, the 512 descriptors of the
    killed processes' ports, instead of its own 65 536; stopped for 2.5 s it took 36 ticks of its
    backlog and lost the rest (110-155 samples a topic, as in two CI runs). In scratch runs a port
    left by a killed process was made anew at its new owner's size; what differs was not found."""
    if not single_host():
        return _remove_files([], dry_run=False)
    return remove_stale_shm(shm_dir, ports_only=True, min_age_s=STALE_PORT_MIN_AGE_S)


def remove_stale_shm(shm_dir: Path = SHM_DIR, dry_run: bool = False, ports_only: bool = False,
                     min_age_s: float = 0.0) -> dict:
    """Remove :func:`stale_shm_files` (or only list them); returns counts and bytes."""
    return _remove_files(stale_shm_files(shm_dir, ports_only, min_age_s), dry_run)


def _remove_files(stale: list[Path], dry_run: bool) -> dict:
    """Remove these Fast DDS SHM files (or only count them): files, ports, segments, bytes."""
    size = 0
    removed = 0
    for f in stale:
        try:
            size += f.stat().st_size
            if not dry_run:
                f.unlink()
            removed += 1
        except FileNotFoundError:
            pass
    objects = {_SHM_OBJECT.fullmatch(f.name).group(1) for f in stale}
    return {'files': removed, 'ports': sum(1 for o in objects if o.startswith('fastdds_port')),
            'segments': sum(1 for o in objects if not o.startswith('fastdds_port')), 'bytes': size,
            'dry_run': dry_run}


def fresh_domain_id(first: int = 160, last: int = 230, shm_dir: Path = SHM_DIR, start: int | None = None) -> int:
    """A ROS domain in [first, last] with no Fast DDS port of its own in ``shm_dir`` (none in use, none stale).

    The search begins at ``start`` (default ``first``) and wraps around: callers that start at once
    (two test sessions) begin at different domains and rarely take the same one."""
    taken = {port_domain(p) for p in fastdds_ports(shm_dir)}
    span = last - first + 1
    offset = 0 if start is None else (start - first) % span
    for k in range(span):
        d = first + (offset + k) % span
        if d not in taken:
            return d
    raise RuntimeError(f'no ROS domain in {first}..{last} without Fast DDS ports in {shm_dir}: '
                       'remove stale ones with `./oddchain clean-shm`')


PROFILE_PREFIX = 'oddchain-fastdds-'
_PROFILE_NAME = re.compile(re.escape(PROFILE_PREFIX) + r'(\d+)-\w+\.xml')


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:         # someone else's process: alive
        return True
    return True


def stale_profiles(directory: Path | None = None) -> list[Path]:
    """Our profile files in ``directory`` (default: the temp dir) whose process no longer runs."""
    d = Path(directory or tempfile.gettempdir())
    if not d.is_dir():
        return []
    return sorted(f for f in d.iterdir()
                  if (m := _PROFILE_NAME.fullmatch(f.name)) and not _alive(int(m.group(1))))


def remove_stale_profiles(directory: Path | None = None, dry_run: bool = False) -> int:
    """Remove :func:`stale_profiles` (or only count them); returns how many."""
    n = 0
    for f in stale_profiles(directory):
        try:
            if not dry_run:
                f.unlink()
            n += 1
        except FileNotFoundError:
            pass
    return n


#: The health-check timeout of the SHM listening ports of the recorder (``run --record``, ``record``),
#: the process whose job is to lose nothing [ms]; Fast DDS's default is 1000. Fast DDS checks its
#: ports from every process that has one open (``SharedMemGlobal``, the port watchdog): about once a
#: second, each listener waiting on a port must have woken since the last check (an idle one wakes
#: every timeout / 3) and none may still be processing the message it was processing then. A port
#: that fails is marked dead in shared memory; its listener builds a new, empty one (what was queued
#: in it is gone) and the senders find that one again. The timeout that counts is the one of the
#: process that created the port, its listener, so the recorder's own profile sets it. A listener held
#: up for more than about a second (its process stopped, starved of CPU on a loaded machine, or a
#: receive thread waiting on a lock) thus has its port reset, and a reset does not always recover.
#: Measured (2026-12-17, realtime truss runs of 25 s with ``--record``, the recorder stopped with
#: SIGSTOP and continued): with the default, a pause lost every message sent during it, and of 13
#: runs with one 3 s pause (9 at the default announcement period, 4 at 0.25 s) the recording ended
#: at the pause in 1 (every topic; its stats said nothing was missing) and one vertex's angles and
#: torques never came back in 3. With 5000 ms and three 2.5 s pauses per run, in 5 of 5 runs every
#: vertex's topics were complete (2500 of 2500 ticks, against 1750 with the default; the bridge's
#: states lost ~500: its 512 KiB segment filled while the recorder slept). The
#: cost: a process that opens the port of a recorder that died (SIGKILL) waits up to this long before
#: it takes the port for dead, and an idle recorder's listener wakes every 1.7 s.
#: ``$ODDCHAIN_RECORDER_SHM_HEALTH_MS`` sets another value (0: Fast DDS's default).
RECORDER_HEALTH_CHECK_MS = 5000
#: [s] how long a sender waits for the lock of a reader's SHM port before it gives the message up for
#: that reader: Fast DDS builds its interprocess mutexes with a timeout (its third-party boost config:
#: BOOST_INTERPROCESS_TIMEOUT_WHEN_LOCKING_DURATION_MS 1000; read in its source). A reader stopped
#: while its listening thread holds that lock (README, Recordings) stops every sender's thread at its
#: next message to it for 1 s, and the message is not delivered to it: each sending thread loses about
#: one message a second of the stop (CI, 2026-12-23: a realtime run stood still 2.5 s; its stopped
#: recorder lacked 3 of the bridge's messages and 2 of each of three vertices'). Reliable repair did
#: not bring them back (most likely they had left the writers' histories, 10 states or 50 control
#: messages, before the reader asked for them; not traced). Lockstep runs that stood still got only
#: 23-33 ticks ahead in a 2.5 s stop (~0.1 s a tick), and their stopped recorders lost nothing where
#: that was checked strictly (3 runs): what held them is not found.
SHM_LOCK_TIMEOUT_S = 1.0


#: What one sample takes in its sender's SHM segment [bytes], whatever its size up to a few hundred
#: bytes (a buffer and its bookkeeping): measured (2026-12-21, realtime truss with ``--record``, the
#: recorder stopped 2.5 s) from what the 512 KiB default held before it reclaimed buffers: the
#: bridge's six topics kept 65-84 ticks (0.98-1.3 KiB a sample), a vertex's two 237 (1.1 KiB).
SHM_SAMPLE_BYTES = 1280
#: Environment variable: the SHM segment [bytes] of the node processes started with it (0 or unset:
#: Fast DDS's default, 512 KiB). ``run --record`` sets it for the bridge and the vertices
#: (:func:`segment_for`) unless it is set already.
SEGMENT_ENV = 'ODDCHAIN_SHM_SEGMENT_BYTES'


def segment_for(samples_per_tick: int, control_period: float,
                hold_s: float = RECORDER_HEALTH_CHECK_MS / 1000) -> int:
    """A sender's SHM segment [bytes] that holds ``hold_s`` of its samples, ``samples_per_tick`` per
    tick of ``control_period`` s (a whole number of Fast DDS's default 512 KiB, at least one).

    A sender keeps each sample's buffer in its own segment until every reader has taken it, and
    reclaims the oldest when the segment is full: with the default 512 KiB a recorder held up for
    2.5 s lost 166-185 of the bridge's 250 states and up to 13 of each vertex's angles and torques.
    Sized for the recorder's health-check window, a recorder held up for up to that long loses
    nothing at 100 ticks a second (a lockstep run, which ticks faster, waits for its recorder
    instead: ``recorder_pace.RECORDER_LAG_TICKS``)."""
    if samples_per_tick < 0 or not control_period > 0 or not hold_s >= 0:
        raise ValueError(f'samples_per_tick = {samples_per_tick}, control_period = {control_period}, '
                         f'hold_s = {hold_s}: need >= 0, > 0 and >= 0')
    need = int(samples_per_tick * SHM_SAMPLE_BYTES * hold_s / control_period)
    return max(1, -(-need // DEFAULT_SEGMENT_BYTES)) * DEFAULT_SEGMENT_BYTES


def env_count(name: str, default: int = 0) -> int:
    """The integer >= 0 in ``$name`` (``default`` where unset or empty); refused by name otherwise."""
    raw = os.environ.get(name, '') or str(default)
    try:
        value = int(raw)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f'{name} = {raw!r} is not allowed: an integer >= 0 (0: Fast DDS default)')
    return value


#: How often the participants of ours announce themselves (SPDP) [s]; 0: Fast DDS's default (3 s).
#: A process that joins a running run (``record``, ``topic list``, ``viz``, a user's RViz2) learns of
#: most of the run's participants only from their periodic announcement, whatever its own profile
#: says: ``oddchain bench discovery`` (2026-12-17, realtime truss, 10 joiners each) saw every
#: publisher after a median of 1.63 s with the default and 0.38 s with 0.25 s, at no measurable CPU
#: cost. Not adopted: with 0.25 s, in 3 of ~20 runs of a test that joins a realtime run again and
#: again (tests/test_live.py, live sets and kicks) the run's recorder stopped receiving every topic
#: mid-run, and never in 8 runs at the default. A recorder held up for over a second can end that way
#: (:data:`RECORDER_HEALTH_CHECK_MS`, now 5 s); whether the shorter period held it up is not shown, as
#: the stall did not come back in 14 runs of that test (2026-12-17, under one CPU hog, either check).
#: ``$ODDCHAIN_DDS_ANNOUNCEMENT_S`` sets it for the processes started with it (the bench, or a user
#: who prefers fast discovery to that risk).
ANNOUNCEMENT_S = 0.0


#: Fast DDS's own announcement period [s] (its default ``leaseDuration_announcementperiod``).
FASTDDS_ANNOUNCEMENT_S = 3.0


#: Environment variable that sets the announcement period [s] of the processes started with it ('0':
#: Fast DDS's default), for a comparison (``oddchain bench discovery``).
ANNOUNCEMENT_ENV = 'ODDCHAIN_DDS_ANNOUNCEMENT_S'


def env_period(name: str, default: float) -> float:
    """The period [s] in ``$name`` (``default`` where unset or empty; 0: Fast DDS's default), in [0, 60];
    refused by name otherwise."""
    text = os.environ.get(name, '').strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0 <= value <= 60:
        raise ValueError(f'{name} = {text!r} is not allowed: a period in [0, 60] s (0: Fast DDS default)')
    return value


def announcement_period() -> float:
    """ANNOUNCEMENT_S, or the period in ``$ODDCHAIN_DDS_ANNOUNCEMENT_S`` (0: Fast DDS's default)."""
    return env_period(ANNOUNCEMENT_ENV, ANNOUNCEMENT_S)


def discovery_period() -> float:
    """The announcement period in force [s]: :func:`announcement_period`, or Fast DDS's 3 s where that is 0.
    A process that joins a running run has seen every participant's periodic announcement only once
    it has been on the domain this long."""
    return announcement_period() or FASTDDS_ANNOUNCEMENT_S


#: The heartbeat period [s] of the reliable writers of a process that is not on our one-host profile
#: (not :func:`single_host`: a run over several hosts, ``ROS_STATIC_PEERS``, or the user's own
#: ``FASTDDS_BUILTIN_TRANSPORTS``); on one host runs keep Fast DDS's 3 s (FASTDDS_HEARTBEAT_S). A
#: reliable sample lost on the way is sent again once the reader learns from a heartbeat that it
#: missed it, and the reader holds the later samples of that writer until then. The bridge's
#: ``tick_resend`` (0.25 s) sends new samples after a lost one, but with Fast DDS's period that did not
#: always repair it over a lossy link: ``oddchain bench link`` (2026-12-22, lockstep truss with two
#: vertices on the far side of a veth shaped to drop packets, 4 runs each) saw 5 ticks wait past
#: ``tick_timeout`` (2 s) and a tick loop of 6.53 s (median) with 3 s, none and 2.84 s with 0.1 s; over
#: the plain link 2.01 s and 1.84 s, on one host 1.80 s and 1.68 s (no cost seen).
#: ``$ODDCHAIN_DDS_HEARTBEAT_S`` sets another period for the processes started with it (0: Fast DDS's).
MULTIHOST_HEARTBEAT_S = 0.1

#: Fast DDS's own heartbeat period of a reliable writer [s] (``WriterTimes::heartbeat_period``).
FASTDDS_HEARTBEAT_S = 3.0

#: Environment variable that sets the writers' heartbeat period [s] ('0': Fast DDS's default).
HEARTBEAT_ENV = 'ODDCHAIN_DDS_HEARTBEAT_S'


#: The heartbeat period [s] of a recorder's reliable writers (its progress, its leaving word, its ready
#: message), on one host too. A reliable reader acknowledges a sample only when a heartbeat asks, so
#: a stopping recorder waited for the next one for the bridge's acknowledgement that it leaves
#: (``recorder_node.LEAVING_ACK_S``). Measured (2026-12-24, lockstep truss, an ``oddchain record``
#: Ctrl-C'd, scratch): with Fast DDS's 3 s the acknowledgement came after 0.32-0.69 s (4 runs), and
#: with the bridge stopped 1.5 s at the Ctrl-C after 4.5-4.6 s (2 runs) or not within 5 s (2 of 4);
#: with 0.1 s after 0.106-0.108 s (5) and 1.19-1.31 s (5).
RECORDER_HEARTBEAT_S = 0.1


def heartbeat_period(default: float | None = None) -> float:
    """The reliable writers' heartbeat period [s] of this process (0: Fast DDS's default): that of
    ``$ODDCHAIN_DDS_HEARTBEAT_S``, else ``default`` where given, else MULTIHOST_HEARTBEAT_S where
    not :func:`single_host`, else 0."""
    if default is None:
        default = 0.0 if single_host() else MULTIHOST_HEARTBEAT_S
    return env_period(HEARTBEAT_ENV, default)


def _duration(seconds: float) -> str:
    sec = int(seconds)
    return f'<sec>{sec}</sec><nanosec>{int(round((seconds - sec) * 1e9))}</nanosec>'


#: The first announcements (SPDP) of each process that starts with a run: count and period [s]
#: (what runs use: 30, 0.2 s apart, the first 6 s of each process); (0, 0.0) would be Fast DDS's
#: own, 5 at 0.1 s, then one every 3 s (FASTDDS_ANNOUNCEMENT_S).
#:
#: A run's processes start one after another over 1-3 s (their imports share 2 cores), and a process
#: that announces itself first does so before the later ones listen. With Fast DDS's own those later
#: ones learned of it only from its next periodic announcement, up to 3 s on: a lockstep walker's
#: tick 0 (7 processes) came 2.3-2.6 s after its processes were all started in 4 runs and 4.9-5.4 s
#: in 6, nothing in between (2026-12-22, scratch). With 30 at 0.2 s it came after 2.5-3.0 s in 5 of
#: 5 runs; ``oddchain bench discovery`` times it from the launch, runs alternating (2026-12-22: median
#: 3.39 s with them, 5.98 s with Fast DDS's).
#:
#: Adopted on the evening of 2026-12-22. Tried earlier that day and put back: 3 of 4 test-suite runs
#: with them had one failure each, all in a run's first seconds. A cause of each has been found and
#: mended since: a joined recorder losing 551 samples (a lockstep run did not wait for a joined
#: recorder; seen without them too); a 2 s stall of the vertices' torques (most likely a reader stopped
#: by a test, which stops the senders to its SHM port: README, Recordings); vertices timing out early
#: in the dead-vertex test (stale 512-descriptor SHM ports of killed processes, seen without them too:
#: :func:`remove_stale_ports`). With them the suite passed in every run since (README, Known gaps,
#: discovery). ``$ODDCHAIN_DDS_INITIAL_ANNOUNCEMENTS`` ('COUNT,PERIOD', or '0' for Fast DDS's) sets
#: others for the processes started with it.
INITIAL_ANNOUNCEMENTS = (30, 0.2)

#: Environment variable that sets :data:`INITIAL_ANNOUNCEMENTS` ('0': Fast DDS's default).
INITIAL_ANNOUNCEMENTS_ENV = 'ODDCHAIN_DDS_INITIAL_ANNOUNCEMENTS'


def initial_announcements() -> tuple[int, float]:
    """INITIAL_ANNOUNCEMENTS, or those of ``$ODDCHAIN_DDS_INITIAL_ANNOUNCEMENTS`` ((0, 0.0): Fast DDS's)."""
    text = os.environ.get(INITIAL_ANNOUNCEMENTS_ENV, '').strip()
    if not text:
        return INITIAL_ANNOUNCEMENTS
    if text == '0':
        return (0, 0.0)
    try:
        count_text, period_text = text.split(',')
        count, period = int(count_text), float(period_text)
    except ValueError:
        count, period = -1, 0.0
    if not (1 <= count <= 1000 and 0 < period <= 10):
        raise ValueError(f'{INITIAL_ANNOUNCEMENTS_ENV} = {text!r} is not allowed: COUNT,PERIOD with a count in '
                         "[1, 1000] and a period in (0, 10] s, or '0' (Fast DDS default)")
    return count, period


def profile_xml(port_queue_capacity: int = 0, segment_bytes: int = 0, reader_data_sharing: bool = True,
                transports: bool = True, announcement_s: float = 0.0, health_check_ms: int = 0,
                initial_announcements: tuple[int, float] = (0, 0.0), heartbeat_s: float = 0.0) -> str:
    """The profiles document: a default participant without type propagation (:data:`TYPE_PROPAGATION`),
    with a sized SHM transport (where ``transports`` and a size or ``health_check_ms`` is set;
    ``health_check_ms``: the SHM ports' health-check timeout,
    :data:`RECORDER_HEALTH_CHECK_MS`), its announcement period (``announcement_s`` > 0; 0: Fast
    DDS's default) and its first announcements (``initial_announcements``: count and period [s],
    :data:`INITIAL_ANNOUNCEMENTS`; count 0: Fast DDS's default); default writers with a heartbeat
    period of ``heartbeat_s`` (> 0; 0: Fast DDS's, :data:`MULTIHOST_HEARTBEAT_S`) and, without
    ``reader_data_sharing``, default readers without data sharing."""
    if port_queue_capacity < 0 or segment_bytes < 0 or health_check_ms < 0:
        raise ValueError(f'port_queue_capacity = {port_queue_capacity}, segment_bytes = {segment_bytes}, '
                         f'health_check_ms = {health_check_ms}: must be >= 0 (0: Fast DDS default)')
    if not heartbeat_s >= 0:
        raise ValueError(f'heartbeat_s = {heartbeat_s}: must be >= 0 [s] (0: Fast DDS default)')
    if not announcement_s >= 0:
        raise ValueError(f'announcement_s = {announcement_s}: must be >= 0 [s] (0: Fast DDS default)')
    count, period = initial_announcements
    if count < 0 or (count and not period > 0):
        raise ValueError(f'initial_announcements = {initial_announcements}: a count >= 0 (0: Fast DDS default) '
                         'and a period > 0 [s]')
    body, rtps, discovery = '', '', ''
    if announcement_s:
        discovery += f'<leaseAnnouncement>{_duration(announcement_s)}</leaseAnnouncement>'
    if count:
        discovery += (f'<initialAnnouncements><count>{int(count)}</count><period>{_duration(period)}</period>'
                      '</initialAnnouncements>')
    if discovery:
        rtps += f'    <builtin><discovery_config>{discovery}</discovery_config></builtin>\n'
    if transports and (port_queue_capacity or segment_bytes or health_check_ms):
        shm = ''.join([f'<segment_size>{segment_bytes}</segment_size>' if segment_bytes else '',
                       f'<port_queue_capacity>{port_queue_capacity}</port_queue_capacity>'
                       if port_queue_capacity else '',
                       f'<healthy_check_timeout_ms>{health_check_ms}</healthy_check_timeout_ms>'
                       if health_check_ms else ''])
        body += ('  <transport_descriptors>\n'
                 f'    <transport_descriptor><transport_id>oddchain_shm</transport_id><type>SHM</type>{shm}'
                 '</transport_descriptor>\n'
                 '    <transport_descriptor><transport_id>oddchain_udp_lo</transport_id><type>UDPv4</type>'
                 '<interfaces><allowlist><interface name="127.0.0.1"/></allowlist></interfaces>'
                 '</transport_descriptor>\n'
                 '  </transport_descriptors>\n')
        rtps += ('    <userTransports><transport_id>oddchain_shm</transport_id>'
                 '<transport_id>oddchain_udp_lo</transport_id></userTransports>\n'
                 '    <useBuiltinTransports>false</useBuiltinTransports>\n')
    rtps += ('    <propertiesPolicy><properties><property><name>fastdds.type_propagation</name>'
             f'<value>{TYPE_PROPAGATION}</value></property></properties></propertiesPolicy>\n')
    body += ('  <participant profile_name="oddchain_participant" is_default_profile="true"><rtps>\n'
             f'{rtps}  </rtps></participant>\n')
    if heartbeat_s:
        body += ('  <data_writer profile_name="oddchain_writer" is_default_profile="true">\n'
                 f'    <times><heartbeat_period>{_duration(heartbeat_s)}</heartbeat_period></times>\n'
                 '  </data_writer>\n')
    if not reader_data_sharing:
        body += ('  <data_reader profile_name="oddchain_reader" is_default_profile="true">\n'
                 '    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>\n'
                 '  </data_reader>\n')
    return _HEAD + body + '</profiles>\n'


def use_profile(port_queue_capacity: int = 0, segment_bytes: int = 0, reader_data_sharing: bool = True,
                health_check_ms: int = 0, with_run: bool = False, heartbeat_s: float | None = None) -> str:
    """Write the profile (with the announcement period of :func:`announcement_period` and the writers'
    heartbeat period ``heartbeat_s``, default :func:`heartbeat_period`) and set
    ``FASTDDS_DEFAULT_PROFILES_FILE`` (call before ``rclpy.init``). Every node process of ours calls
    it (``node_main.run_node`` for those that need nothing else). ``with_run``: a process the launcher
    starts with a run (its nodes, recorder, camera), which announces itself as
    :func:`initial_announcements` says; a process that joins a running run gains nothing by it.

    Returns the file's path, or '' where a profiles file is already set (by the user, or by this
    process for a node with its own sizes). A profile of ours that another process wrote (inherited
    from the launcher, or from ``oddchain vertex``, which made its own participant first) is not the
    user's: this process writes its own."""
    if _profile_set_here_or_by_user():
        return ''
    xml = profile_xml(port_queue_capacity, segment_bytes, reader_data_sharing, transports=single_host(),
                      announcement_s=announcement_period(), health_check_ms=health_check_ms,
                      initial_announcements=initial_announcements() if with_run else (0, 0.0),
                      heartbeat_s=heartbeat_period() if heartbeat_s is None else heartbeat_s)
    fd, path = tempfile.mkstemp(prefix=f'{PROFILE_PREFIX}{os.getpid()}-', suffix='.xml')
    with os.fdopen(fd, 'w') as fh:
        fh.write(xml)
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = path
    atexit.register(lambda: os.path.exists(path) and os.unlink(path))
    return path


def _profile_set_here_or_by_user() -> bool:
    """Whether ``FASTDDS_DEFAULT_PROFILES_FILE`` names a file of the user's or one this process wrote
    (not one of ours by another process: its pid in the name, :data:`PROFILE_PREFIX`)."""
    path = os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE')
    if not path:
        return False
    ours = _PROFILE_NAME.fullmatch(Path(path).name)
    return ours is None or int(ours.group(1)) == os.getpid()
