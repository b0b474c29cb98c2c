"""The Fast DDS profiles: SHM sizes of the recorder and the load generator, every node's announcement
period, a run's processes' first announcements, stale SHM and profile files."""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import pytest

from oddchain_nodes.dds_profile import fresh_domain_id, profile_xml, single_host, use_profile

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def test_single_host_profile_sizes_shm_and_keeps_udp_on_loopback():
    root = ET.fromstring(profile_xml(port_queue_capacity=65536, reader_data_sharing=False))
    shm, udp = root.iter(f'{NS}transport_descriptor')
    assert shm.findtext(f'{NS}type') == 'SHM' and shm.findtext(f'{NS}port_queue_capacity') == '65536'
    assert shm.find(f'{NS}segment_size') is None                  # 0: Fast DDS's own default
    assert udp.findtext(f'{NS}type') == 'UDPv4'
    assert [i.get('name') for i in udp.iter(f'{NS}interface')] == ['127.0.0.1']
    part = root.find(f'{NS}participant')
    assert part.get('is_default_profile') == 'true'
    assert part.findtext(f'{NS}rtps/{NS}useBuiltinTransports') == 'false'
    assert root.find(f'{NS}data_reader').findtext(f'.//{NS}kind') == 'OFF'


def _rtps_elements(root) -> list[str]:
    return [e.tag.replace(NS, '') for e in root.find(f'{NS}participant/{NS}rtps')]


def test_without_transports_only_the_reader_settings_and_type_propagation_remain():
    root = ET.fromstring(profile_xml(port_queue_capacity=65536, reader_data_sharing=False, transports=False))
    assert root.find(f'{NS}transport_descriptors') is None and _rtps_elements(root) == ['propertiesPolicy']
    assert root.find(f'{NS}data_reader') is not None
    bare = ET.fromstring(profile_xml())                                       # nothing asked: Fast DDS's,
    assert _rtps_elements(bare) == ['propertiesPolicy'] and len(bare) == 1     # but for type propagation
    prop = bare.find(f'.//{NS}property')
    assert (prop.findtext(f'{NS}name'), prop.findtext(f'{NS}value')) == ('fastdds.type_propagation', 'disabled')


def test_the_announcement_period_is_set_with_or_without_transports(monkeypatch):
    from oddchain_nodes.dds_profile import ANNOUNCEMENT_ENV, ANNOUNCEMENT_S, announcement_period
    for transports in (True, False):
        root = ET.fromstring(profile_xml(segment_bytes=2 ** 20, transports=transports, announcement_s=0.25))
        lease = root.find(f'{NS}participant/{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}leaseAnnouncement')
        assert (lease.findtext(f'{NS}sec'), lease.findtext(f'{NS}nanosec')) == ('0', '250000000')
        assert (root.find(f'{NS}transport_descriptors') is not None) == transports
    lease = ET.fromstring(profile_xml(announcement_s=2.5)).find(f'.//{NS}leaseAnnouncement')
    assert (lease.findtext(f'{NS}sec'), lease.findtext(f'{NS}nanosec')) == ('2', '500000000')
    with pytest.raises(ValueError, match='announcement_s = -1'):
        profile_xml(announcement_s=-1)
    monkeypatch.delenv(ANNOUNCEMENT_ENV, raising=False)
    assert announcement_period() == ANNOUNCEMENT_S == 0.0           # runs keep Fast DDS's default (why: dds_profile)
    monkeypatch.setenv(ANNOUNCEMENT_ENV, '0.25')
    assert announcement_period() == 0.25
    monkeypatch.setenv(ANNOUNCEMENT_ENV, 'fast')
    with pytest.raises(ValueError, match="ODDCHAIN_DDS_ANNOUNCEMENT_S = 'fast' is not allowed"):
        announcement_period()



def test_a_runs_processes_announce_themselves_often_at_first_and_fast_dds_reads_it(monkeypatch, tmp_path):
    """A process started with a run announces itself as INITIAL_ANNOUNCEMENTS says (30 at 0.2 s) or
    the environment's 'COUNT,PERIOD' ('0': Fast DDS's own, no file for it) before the period runs
    keep; a process that joins a run (``with_run`` unset) gets no file for it. A bad value is refused by
    name, and Fast DDS reads the document without an XML error (an element it does not know is an
    error, and the node starts without the profile)."""
    import subprocess
    import sys
    from oddchain_nodes.dds_profile import INITIAL_ANNOUNCEMENTS, INITIAL_ANNOUNCEMENTS_ENV, initial_announcements
    first = ET.fromstring(profile_xml(initial_announcements=(30, 0.2), announcement_s=2.5)).find(
        f'{NS}participant/{NS}rtps/{NS}builtin/{NS}discovery_config')
    ia = first.find(f'{NS}initialAnnouncements')
    assert ia.findtext(f'{NS}count') == '30'
    assert (ia.findtext(f'{NS}period/{NS}sec'), ia.findtext(f'{NS}period/{NS}nanosec')) == ('0', '200000000')
    assert first.find(f'{NS}leaseAnnouncement/{NS}sec').text == '2'          # beside the period, in one element
    with pytest.raises(ValueError, match='initial_announcements'):
        profile_xml(initial_announcements=(5, 0.0))
    monkeypatch.delenv(INITIAL_ANNOUNCEMENTS_ENV, raising=False)
    assert initial_announcements() == INITIAL_ANNOUNCEMENTS == (30, 0.2)       # runs (why: dds_profile)
    for text, want in (('0', (0, 0.0)), ('12,0.5', (12, 0.5)), ('30,0.2', INITIAL_ANNOUNCEMENTS)):
        monkeypatch.setenv(INITIAL_ANNOUNCEMENTS_ENV, text)
        assert initial_announcements() == want
    for bad in ('often', '0,1', '5,-1', '5'):
        monkeypatch.setenv(INITIAL_ANNOUNCEMENTS_ENV, bad)
        with pytest.raises(ValueError, match=f"ODDCHAIN_DDS_INITIAL_ANNOUNCEMENTS = '{bad}' is not allowed"):
            initial_announcements()
    monkeypatch.delenv(INITIAL_ANNOUNCEMENTS_ENV)
    monkeypatch.setattr('tempfile.tempdir', str(tmp_path))
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')          # use_profile sets it: monkeypatch puts it back
    monkeypatch.delenv('ODDCHAIN_DDS_ANNOUNCEMENT_S', raising=False)
    monkeypatch.setenv(INITIAL_ANNOUNCEMENTS_ENV, '0')
    first = f'.//{NS}initialAnnouncements'
    assert ET.parse(use_profile(with_run=True)).getroot().find(first) is None     # Fast DDS's
    monkeypatch.delenv(INITIAL_ANNOUNCEMENTS_ENV)
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    assert ET.parse(use_profile()).getroot().find(first) is None                  # a joiner: Fast DDS's
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    path = use_profile(with_run=True)
    assert ET.parse(path).getroot().find(f'.//{NS}initialAnnouncements/{NS}count').text == '30'
    env = dict(os.environ, FASTDDS_DEFAULT_PROFILES_FILE=path)
    out = subprocess.run([sys.executable, '-c', 'import rclpy; rclpy.init(); rclpy.create_node("reads_profile")'],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and 'XMLPARSER' not in out.stderr and 'Error' not in out.stderr, out.stderr

def test_writers_off_the_one_host_profile_get_a_short_heartbeat_and_fast_dds_reads_it(monkeypatch, tmp_path):
    """On our one-host profile no heartbeat is set (Fast DDS's 3 s); a process off it (several hosts,
    or transports of the user's) gets MULTIHOST_HEARTBEAT_S in a default writer profile, which Fast DDS
    reads without an XML error; the environment sets another period, a bad one is refused by name."""
    import subprocess
    import sys
    from oddchain_nodes.dds_profile import HEARTBEAT_ENV, MULTIHOST_HEARTBEAT_S, heartbeat_period
    hb = ET.fromstring(profile_xml(heartbeat_s=0.1)).find(f'{NS}data_writer')
    assert hb.get('is_default_profile') == 'true'
    assert (hb.findtext(f'{NS}times/{NS}heartbeat_period/{NS}sec'),
            hb.findtext(f'{NS}times/{NS}heartbeat_period/{NS}nanosec')) == ('0', '100000000')
    assert ET.fromstring(profile_xml()).find(f'{NS}data_writer') is None
    with pytest.raises(ValueError, match='heartbeat_s = -1'):
        profile_xml(heartbeat_s=-1)
    monkeypatch.delenv(HEARTBEAT_ENV, raising=False)
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    assert heartbeat_period() == 0.0                                  # one host: Fast DDS's
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    assert heartbeat_period() == MULTIHOST_HEARTBEAT_S == 0.1
    monkeypatch.setenv(HEARTBEAT_ENV, '0')
    assert heartbeat_period() == 0.0
    monkeypatch.setenv(HEARTBEAT_ENV, '0.5')
    assert heartbeat_period() == 0.5
    monkeypatch.setenv(HEARTBEAT_ENV, 'often')
    with pytest.raises(ValueError, match="ODDCHAIN_DDS_HEARTBEAT_S = 'often' is not allowed"):
        heartbeat_period()
    monkeypatch.delenv(HEARTBEAT_ENV)
    monkeypatch.setattr('tempfile.tempdir', str(tmp_path))
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    monkeypatch.delenv('ODDCHAIN_DDS_ANNOUNCEMENT_S', raising=False)
    path = use_profile()                                              # a joiner gets it too
    got = ET.parse(path).getroot().find(f'{NS}data_writer/{NS}times/{NS}heartbeat_period/{NS}nanosec')
    assert got.text == '100000000'
    env = dict(os.environ, FASTDDS_DEFAULT_PROFILES_FILE=path)
    out = subprocess.run([sys.executable, '-c', 'import rclpy; rclpy.init(); n = rclpy.create_node("reads_hb"); '
                          'from std_msgs.msg import String; n.create_publisher(String, "hb_probe", 10)'],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and 'XMLPARSER' not in out.stderr and 'Error' not in out.stderr, out.stderr


def test_a_recorders_writers_get_a_short_heartbeat_on_one_host_too(monkeypatch, tmp_path):
    """A recorder's profile has RECORDER_HEARTBEAT_S (its leaving word is acknowledged at the next
    heartbeat) where the other one-host processes keep Fast DDS's 3 s; the environment's period wins."""
    from oddchain_nodes.dds_profile import HEARTBEAT_ENV, RECORDER_HEARTBEAT_S
    from oddchain_nodes.recorder_node import use_recorder_profile

    def heartbeat_ns(path):
        return ET.parse(path).getroot().findtext(f'{NS}data_writer/{NS}times/{NS}heartbeat_period/{NS}nanosec')
    monkeypatch.setattr('tempfile.tempdir', str(tmp_path))
    monkeypatch.delenv(HEARTBEAT_ENV, raising=False)
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    assert single_host() and RECORDER_HEARTBEAT_S == 0.1
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    assert heartbeat_ns(use_recorder_profile()) == '100000000'
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    assert ET.parse(use_profile(with_run=True)).getroot().find(f'{NS}data_writer') is None     # a node: Fast DDS's
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    monkeypatch.setenv(HEARTBEAT_ENV, '0.5')
    assert heartbeat_ns(use_recorder_profile()) == '500000000'


def test_fastdds_builtin_transports_udpv4_does_not_keep_a_localhost_run_off_shared_memory(tmp_path):
    """Pins what rmw_fastrtps does (measured 2026-12-22) that the docs of the SIGKILL tests rely on:
    under LOCALHOST discovery it adds an SHM transport of its own to a participant, so with
    ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` a process still listens on a Fast DDS SHM port (and its
    samples to a process on this host go through it). Should an rmw update change that, the tests'
    fixture (test_dds_faults.off_profile) and the README (Faults) are to be read again."""
    import subprocess
    import sys
    code = ('import rclpy; rclpy.init(); n = rclpy.create_node("shm_probe"); '
            "print(sum('/dev/shm/fastdds_port' in line for line in open('/proc/self/maps')))")
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS='UDPv4', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip().splitlines()[-1]) >= 1, out.stdout


def test_a_runs_senders_get_segments_that_hold_the_recorders_health_check_window(monkeypatch, tmp_path):
    """Every run's (a recorder can join one started without it), sized by what each sends: the bridge
    its state, clock and encoders in either clock (not the vertices' angles and torques as well)."""
    from oddchain_nodes.core.scenario import load
    from oddchain_nodes.dds_profile import (DEFAULT_SEGMENT_BYTES, RECORDER_HEALTH_CHECK_MS, SEGMENT_ENV,
                                            SHM_SAMPLE_BYTES, env_count, segment_for)
    from oddchain_nodes.dds_run import bridge_spec, per_tick_topics, use_sender_segments, vertex_specs
    hold = RECORDER_HEALTH_CHECK_MS / 1000
    for n, period in ((2, 0.01), (6, 0.01), (24, 0.01), (6, 0.002)):
        seg = segment_for(n, period)
        assert seg % DEFAULT_SEGMENT_BYTES == 0
        assert n * SHM_SAMPLE_BYTES * hold / period <= seg < n * SHM_SAMPLE_BYTES * hold / period + DEFAULT_SEGMENT_BYTES
    assert segment_for(0, 0.01) == DEFAULT_SEGMENT_BYTES
    with pytest.raises(ValueError, match='control_period = 0'):
        segment_for(2, 0)
    # the truss's bridge (state, clock, 4 encoders) and vertices (angle, torque)
    scn = load('truss', {})
    monkeypatch.delenv(SEGMENT_ENV, raising=False)
    for clock in ('realtime', 'lockstep'):
        specs = [bridge_spec(scn, {}, clock, tmp_path / 'r.json')] + vertex_specs(scn, clock)
        use_sender_segments(specs[0], specs[1:], scn)
        assert specs[0].env[SEGMENT_ENV] == str(segment_for(len(per_tick_topics(scn, 'realtime')), 0.01)) == str(4 << 20)
        assert [s.env[SEGMENT_ENV] for s in specs[1:]] == [str(segment_for(2, 0.01))] * 4 == [str(3 << 19)] * 4
    # a size the user set is every node's, the run's sizes are not put over it
    specs = [bridge_spec(scn, {}, 'realtime', tmp_path / 'r.json')]
    monkeypatch.setenv(SEGMENT_ENV, '0')
    use_sender_segments(specs[0], [], scn)
    assert SEGMENT_ENV not in specs[0].env and env_count(SEGMENT_ENV) == 0
    monkeypatch.setenv(SEGMENT_ENV, 'lots')
    with pytest.raises(ValueError, match="ODDCHAIN_SHM_SEGMENT_BYTES = 'lots' is not allowed: an integer >= 0"):
        env_count(SEGMENT_ENV)


def test_negative_sizes_are_refused_by_name():
    with pytest.raises(ValueError, match='port_queue_capacity = -1'):
        profile_xml(port_queue_capacity=-1)
    with pytest.raises(ValueError, match='health_check_ms = -5'):
        profile_xml(health_check_ms=-5)


def test_the_recorders_profile_has_a_long_shm_health_check(monkeypatch, tmp_path):
    """The recorder's SHM port: 65 536 descriptors and a 5 s health check (its own profile sets it:
    the timeout that counts is the one of the process that creates the port); the environment's values
    replace them, 0 leaves Fast DDS's default out of the file, and a bad value is refused by name."""
    from oddchain_nodes.dds_profile import RECORDER_HEALTH_CHECK_MS
    from oddchain_nodes.recorder_node import use_recorder_profile
    shm = ET.fromstring(profile_xml(health_check_ms=5000)).find(f'.//{NS}transport_descriptor')
    assert shm.findtext(f'{NS}healthy_check_timeout_ms') == '5000' and shm.find(f'{NS}port_queue_capacity') is None
    monkeypatch.setattr('tempfile.tempdir', str(tmp_path))
    for env, want in (({}, (str(RECORDER_HEALTH_CHECK_MS), '65536')),
                      ({'ODDCHAIN_RECORDER_SHM_HEALTH_MS': '0', 'ODDCHAIN_RECORDER_PORT_QUEUE': '1024'}, (None, '1024'))):
        # use_profile sets FASTDDS_DEFAULT_PROFILES_FILE itself: setenv first, so that monkeypatch puts
        # back what was there (a profile left set changes every later test's processes).
        monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
        for k in ('ODDCHAIN_RECORDER_SHM_HEALTH_MS', 'ODDCHAIN_RECORDER_PORT_QUEUE'):
            monkeypatch.delenv(k, raising=False)
        for k, v in env.items():
            monkeypatch.setenv(k, v)
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        path = use_recorder_profile()
        shm = ET.parse(path).getroot().find(f'.//{NS}transport_descriptor')
        assert (shm.findtext(f'{NS}healthy_check_timeout_ms'), shm.findtext(f'{NS}port_queue_capacity')) == want
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '')
    monkeypatch.setenv('ODDCHAIN_RECORDER_SHM_HEALTH_MS', 'long')
    with pytest.raises(SystemExit, match="ODDCHAIN_RECORDER_SHM_HEALTH_MS = 'long' is not allowed"):
        use_recorder_profile()


def test_single_host_only_with_localhost_discovery_and_builtin_transports(monkeypatch):
    for k in ('FASTDDS_BUILTIN_TRANSPORTS', 'ROS_STATIC_PEERS'):
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    assert single_host()
    monkeypatch.setenv('ROS_STATIC_PEERS', '10.0.0.2')             # a multi-host run
    assert not single_host()
    monkeypatch.delenv('ROS_STATIC_PEERS')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    assert not single_host()


def test_fresh_domain_skips_domains_with_ports_in_use_or_left_behind(tmp_path):
    for port in (7400 + 250 * 160 + 11, 7400 + 250 * 161 + 249):   # domains 160 and 161 have ports
        (tmp_path / f'fastdds_port{port}').write_bytes(b'')
    (tmp_path / 'fastdds_0123456789abcdef').write_bytes(b'')        # a segment: not a port
    assert fresh_domain_id(160, 170, shm_dir=tmp_path) == 162
    assert fresh_domain_id(160, 170, shm_dir=tmp_path, start=165) == 165
    assert fresh_domain_id(160, 170, shm_dir=tmp_path, start=170 + 11 * 4) == 170        # start wraps into range
    assert fresh_domain_id(150, 161, shm_dir=tmp_path, start=160) == 150                 # the search wraps
    with pytest.raises(RuntimeError, match='no ROS domain in 160..161'):
        fresh_domain_id(160, 161, shm_dir=tmp_path)


def test_stale_shm_files_are_those_no_process_maps_or_locks(tmp_path):
    import fcntl
    import mmap

    from oddchain_nodes.dds_profile import remove_stale_shm, stale_shm_files

    def group(base, port=False):
        names = [base, base + '_el'] + ([f'sem.{base}_mutex'] if port else [])
        for n in names:
            (tmp_path / n).write_bytes(b'\0' * 4096)
        return names
    stale = group('fastdds_port12345', port=True) + group('fastdds_0123456789abcdef')
    stale += ['fastdds_port12347']                        # a port whose listener left no lock file
    (tmp_path / 'fastdds_port12347').write_bytes(b'\0' * 100)
    locked = group('fastdds_port12349', port=True)        # a live listener holds its lock
    mapped = group('fastdds_fedcba9876543210')            # a live participant maps its segment
    (tmp_path / 'other_file').write_bytes(b'x')           # not Fast DDS's
    with open(tmp_path / 'fastdds_port12349_el', 'ab') as lock_fh, open(tmp_path / 'fastdds_fedcba9876543210', 'r+b') as seg:
        fcntl.flock(lock_fh, fcntl.LOCK_EX)
        mm = mmap.mmap(seg.fileno(), 4096)
        try:
            assert [f.name for f in stale_shm_files(tmp_path)] == sorted(stale)
            r = remove_stale_shm(tmp_path)
        finally:
            mm.close()
    assert r['files'] == len(stale) and r['ports'] == 2 and r['segments'] == 1 and r['bytes'] == 5 * 4096 + 100
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted(locked + mapped + ['other_file'])


def test_a_lock_file_removed_before_its_probe_is_not_made_again(tmp_path):
    """Between the listing of /dev/shm and the probe of a lock file, its owner may remove it: the probe
    must not create it again (a stray lock file of a port that is gone), and it leaves that group alone."""
    from oddchain_nodes.dds_profile import _lock_held
    gone = tmp_path / 'fastdds_port12351_el'
    assert _lock_held(gone) and not gone.exists()
    free = tmp_path / 'fastdds_port12353_el'
    free.write_bytes(b'')
    assert not _lock_held(free) and free.read_bytes() == b''


def test_the_ports_a_process_listens_on_are_those_whose_lock_it_holds(tmp_path):
    import fcntl

    from oddchain_nodes.dds_profile import listening_ports, shallow_ports
    for port, size in ((7003, 52400), (47411, 1352880), (47413, 52400)):
        (tmp_path / f'fastdds_port{port}').write_bytes(b'\0' * size)
        (tmp_path / f'fastdds_port{port}_el').write_bytes(b'')
    with open(tmp_path / 'fastdds_port7003_el', 'ab') as a, open(tmp_path / 'fastdds_port47411_el', 'ab') as b:
        fcntl.flock(a, fcntl.LOCK_EX)
        fcntl.flock(b, fcntl.LOCK_EX)
        mine = listening_ports(shm_dir=tmp_path)
        assert listening_ports(os.getppid(), shm_dir=tmp_path) == {}       # not the parent's locks
    assert mine == {7003: 52400, 47411: 1352880}                          # 47413: nobody's lock
    assert listening_ports(shm_dir=tmp_path) == {}                        # released
    # 52 400 bytes: Fast DDS's default 512 descriptors; 1 352 880: the recorder's 65 536
    assert shallow_ports(mine, 65536) == [7003] and shallow_ports(mine, 512) == []


def test_a_run_removes_only_old_unused_ports_as_it_starts(tmp_path):
    """``remove_stale_ports``: the ports no process uses, made STALE_PORT_MIN_AGE_S ago or earlier; not
    a segment, and not a port made a moment ago (a process may be creating it: not yet mapped or locked)."""
    from conftest import wait_for
    from oddchain_nodes.dds_profile import remove_stale_ports, stale_shm_files
    port = ['fastdds_port7003', 'fastdds_port7003_el']
    for name in port + ['fastdds_0123456789abcdef']:
        (tmp_path / name).write_bytes(b'\0' * 64)
    assert remove_stale_ports(tmp_path)['files'] == 0                     # made a moment ago: kept
    assert stale_shm_files(tmp_path, ports_only=True, min_age_s=0.3) == []
    got = wait_for(lambda: stale_shm_files(tmp_path, ports_only=True, min_age_s=0.3), 5, what='the port to age')
    assert [f.name for f in got] == port                                  # the segment is not a port
    r = stale_shm_files(tmp_path)                                         # no age, all objects: both
    assert len(r) == 3


@pytest.mark.integration
def test_a_live_participants_shm_files_are_not_stale():
    import subprocess
    import sys

    from conftest import wait_for
    from oddchain_nodes.dds_profile import SHM_DIR, stale_shm_files

    before = {f.name for f in SHM_DIR.iterdir()}
    node = subprocess.Popen([sys.executable, '-c', 'import rclpy, time; rclpy.init(); '
                             'n = rclpy.create_node("shm_probe"); print("up", flush=True); time.sleep(60)'],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert node.stdout.readline().strip() == 'up'
        new = wait_for(lambda: {f.name for f in SHM_DIR.iterdir()} - before, 10, what='the participant\'s SHM files')
        assert any(n.startswith('fastdds_port') for n in new) and any(n.endswith('_el') for n in new), new
        assert not new & {f.name for f in stale_shm_files()}
    finally:
        node.kill()
        node.wait()
    # Killed with SIGKILL: its files are left behind, and now stale.
    left = {f.name for f in SHM_DIR.iterdir()} & new
    assert left and left <= {f.name for f in stale_shm_files()}, left


def test_profile_files_of_processes_that_are_gone_are_stale(tmp_path):
    """A process removes its own profile at exit; one killed with SIGKILL leaves it, and only then is it
    stale (its pid is in the file's name)."""
    import os
    import subprocess
    import sys

    from oddchain_nodes.dds_profile import remove_stale_profiles, stale_profiles

    env = {k: v for k, v in os.environ.items() if k != 'FASTDDS_DEFAULT_PROFILES_FILE'}
    env['TMPDIR'] = str(tmp_path)
    code = ('import sys, time; from oddchain_nodes.dds_profile import use_profile; '
            'print(use_profile(64), flush=True); time.sleep(float(sys.argv[1]))')
    done = subprocess.run([sys.executable, '-c', code, '0'], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip().startswith(str(tmp_path)) and not list(tmp_path.iterdir())   # removed at exit
    proc = subprocess.Popen([sys.executable, '-c', code, '60'], env=env, stdout=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert f'-{proc.pid}-' in path and os.path.exists(path)
        assert stale_profiles(tmp_path) == []                 # its process still runs
    finally:
        proc.kill()
        proc.wait()
    other = tmp_path / 'oddchain-fastdds-notapid.xml'          # not one of ours by name: left alone
    other.write_text('')
    assert [str(p) for p in stale_profiles(tmp_path)] == [path]
    assert remove_stale_profiles(tmp_path, dry_run=True) == 1 and os.path.exists(path)
    assert remove_stale_profiles(tmp_path) == 1
    assert sorted(tmp_path.iterdir()) == [other]



def test_a_profile_of_ours_from_another_process_is_replaced_the_users_and_this_ones_are_kept(monkeypatch, tmp_path):
    """use_profile: FASTDDS_DEFAULT_PROFILES_FILE set by the user, or by this process, is kept (''); one
    of ours that another process wrote (a launcher's, inherited by a node it started again) is not
    the user's, and this process writes its own."""
    from oddchain_nodes.dds_profile import PROFILE_PREFIX
    monkeypatch.setattr('tempfile.tempdir', str(tmp_path))
    users = tmp_path / 'mine.xml'
    users.write_text(profile_xml())
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', str(users))
    assert use_profile() == '' and os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == str(users)
    parents = tmp_path / f'{PROFILE_PREFIX}1-abc_12.xml'            # pid 1: not this process
    parents.write_text(profile_xml())
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', str(parents))
    own = use_profile()
    assert own and own != str(parents) and os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == own
    assert use_profile() == '' and os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == own     # its own: kept

_PAIR = '''
import os, sys, time
if sys.argv[1] == 'ours':
    from oddchain_nodes.dds_profile import use_profile
    use_profile()
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(f'pair_{sys.argv[1]}')
me = sys.argv[1]
heard = {}                                            # who -> whether it says it has heard the other
pub = node.create_publisher(String, '/oddchain_test/pair', 10)
node.create_subscription(String, '/oddchain_test/pair', lambda m: heard.update([m.data.split(':')]), 10)
def say():
    rclpy.spin_once(node, timeout_sec=0.02)
    pub.publish(String(data=f"{me}:{int(any(w != me for w in heard))}"))
# Until the other has heard us too (it says so): one that stopped on hearing the other first left it
# nothing to hear when its reader matched later (a make test of 2026-12-25, with 0.5 s left to it).
t0 = time.monotonic()
while time.monotonic() - t0 < 20 and not any(w != me and said == '1' for w, said in heard.items()):
    say()
for _ in range(25):                                   # and that we have heard it
    say()
threads = sorted({open(f'/proc/self/task/{t}/comm').read().strip() for t in os.listdir('/proc/self/task')})
print(sorted(w for w in heard if w != me), ' '.join(threads), flush=True)
'''


@pytest.mark.integration
def test_our_participants_have_no_type_lookup_threads_and_still_talk_to_fast_dds_defaults(tmp_path):
    """dds_profile.TYPE_PROPAGATION: a participant on our profile has none of Fast DDS's TypeLookup
    threads (dds.tls.*, which crashed processes here), one with Fast DDS's defaults has them, and the
    two hear each other (a node of one's own in plain rclpy, matched by type name)."""
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != 'FASTDDS_DEFAULT_PROFILES_FILE'}
    procs = {who: subprocess.Popen([sys.executable, '-c', _PAIR, who], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, env=env) for who in ('ours', 'plain')}
    said = {who: p.communicate(timeout=120) for who, p in procs.items()}
    assert all(p.returncode == 0 for p in procs.values()), said
    (ours, ours_threads), (plain, plain_threads) = (said[w][0].rsplit(']', 1) for w in ('ours', 'plain'))
    assert "'plain'" in ours and "'ours'" in plain, said                 # each heard the other
    assert 'dds.tls' not in ours_threads and 'dds.tls.replies' in plain_threads, said
