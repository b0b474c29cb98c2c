"""The recorder: every chain topic, serialized CDR as it arrives, into MCAP (see ``core/mcap_io``).

A thin shell: rclpy ``raw=True`` subscriptions hand over the serialized bytes and a message info
(source timestamp, publisher sequence number and GID); :class:`McapRecorder` writes them. It never
deserializes.

Why no executor: an rclpy executor costs tens of microseconds per callback, which caps a Python
recorder at a few thousand messages per second. The recorder instead waits on one wait set of all
its subscriptions and, for each ready one, takes every queued message in a tight loop.

* Topics: ``topics`` (``/topic=pkg/msg/Type``) are subscribed at start; once each has matched a
  publisher the recorder publishes one latched message on ``/oddchain/recorder_ready``, which a
  bridge with ``wait_for_recorder`` waits for before tick 0; with ``discover`` every new topic
  under ``prefixes`` is added as it appears on the graph (tracked markers, camera calibration, parameter events; camera images too
  with ``record_images``).
* QoS: reliable, keep last ``depth`` (deep, to ride out bursts) where every publisher offers
  reliable and ``reliable`` is true (a lockstep run); best effort otherwise (a realtime run, whose
  control loop is best effort: the writers then spend nothing on the recorder's acknowledgements);
  ``/chain/events`` (kicks and live sets) always reliable.
* Transport (``dds_profile``): on one host a deep shared-memory listening port (65 536 descriptors,
  ``ODDCHAIN_RECORDER_PORT_QUEUE``), so a best-effort recorder a moment late loses nothing, with a
  5 s health check (``dds_profile.RECORDER_HEALTH_CHECK_MS``), so that a recorder held up for a few
  seconds keeps its port and what was queued in it; readers without data sharing. ``bench
  recorder``: zero loss at 10x the N = 22 realtime load.
* Loss: per topic and publisher, gaps in the publication sequence numbers (``lost``); messages a
  publisher sent before its first one reached us are counted apart (``before_first``).
* Durability: transient local where every publisher keeps its last samples for late readers
  (``/chain/events``, the camera's calibration), so a recorder that joins late still gets them.
* Joining a run that goes on (``oddchain record``, :mod:`oddchain_nodes.live`): the same node, built in
  the command's process with ``attach``: no topics given (every one discovered), no ready message
  (tick 0 is past), the run's metadata from ``/oddchain/run_info``; ``spin(should_stop)`` asks
  the command between rounds whether to stop (Ctrl-C, ``--duration``, the bridge gone at the run's
  end), and the tick check compares ``/chain/state`` with the ticks from its first recorded one.
* Pace: every recorder says how far it has got (``RecorderProgress`` on
  ``/oddchain/recorder_progress``, every ``PROGRESS_S``) and, as it stops, that it leaves (on
  ``/oddchain/recorder_leaving``, waiting up to ``LEAVING_ACK_S`` for the bridge's acknowledgement;
  ``leaving_acknowledged`` and ``leaving_ack_wait_s`` in the stats); a lockstep bridge keeps within
  RECORDER_LAG_TICKS of the slowest (``sim_bridge.recorder_pace``), the run's own or one that joined.
* SIGINT / SIGTERM (also during start-up): stop taking new topics, drain what is queued for ``drain_s``, write the stats
  (metadata record + ``stats_path`` JSON), the summary and the footer, exit 0. SIGKILL: the file
  reads up to its last closed chunk (``chunk_seconds``, default 1 s).
"""
from __future__ import annotations

import importlib
import json
import os
import signal
import socket
import time
from contextlib import ExitStack
from pathlib import Path

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Empty

from oddchain_msgs.msg import RecorderProgress
from oddchain_nodes.core.mcap_io import McapRecorder, message_definition
from oddchain_nodes.dds_profile import (DEFAULT_PORT_QUEUE, RECORDER_HEALTH_CHECK_MS, RECORDER_HEARTBEAT_S, env_count,
                                        heartbeat_period, listening_ports, remove_stale_ports, shallow_ports,
                                        single_host, use_profile)
from oddchain_nodes.launcher import end_process, stacks_on_signal
from oddchain_nodes.node_main import use_rt_priority
from oddchain_nodes.take_loop import shut_down_rclpy
from sim_bridge.recorder_pace import RECORDER_WAIT_S
from sim_bridge.ros_params import declare_number
from sim_bridge.topics import (EVENTS_TOPIC, RECORDER_LEAVING_TOPIC, RECORDER_PROGRESS_TOPIC, RECORDER_READY_TOPIC,
                               STATE_TOPIC, latched_qos, leaving_qos, progress_qos)

DEFAULT_PREFIXES = ['/chain', '/clock', '/parameter_events', '/camera/calibration']
#: The per-tick messages, which carry the bridge's tick.
TICKED_TYPES = ('oddchain_msgs/msg/ChainState', 'oddchain_msgs/msg/EncoderReading', 'oddchain_msgs/msg/VertexAngle',
                'oddchain_msgs/msg/TorqueCommand')
IMAGE_PREFIX = '/camera/image'
#: [s] how often a recorder says how far it has got (RECORDER_PROGRESS_TOPIC).
PROGRESS_S = 0.02
#: [s] the longest a stopping recorder waits for the bridge to acknowledge that it leaves: as long as
#: a lockstep run waits for a recorder that gets no further. A bridge can be held up that long by
#: another recorder: a reader stopped (SIGSTOP, Ctrl-Z) while it holds its SHM port's lock holds every
#: sender to that port (README, Recordings), and a bridge stuck so holds its participant's send lock,
#: which its acknowledgements need too (Fast DDS's sendSync; read in its source, not traced).
#: Acknowledged means in the bridge's reader, not yet taken (``topics.leaving_qos`` keeps it there),
#: and it comes with the recorder's next heartbeat (``dds_profile.RECORDER_HEARTBEAT_S``).
LEAVING_ACK_S = RECORDER_WAIT_S


def find_msg(pkg: str, name: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(pkg)) / 'msg' / f'{name}.msg'


def msg_class(type_name: str):
    pkg, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class RecorderNode(Node):
    def __init__(self, name: str = 'recorder', namespace: str = '/chain', parameter_overrides=None,
                 metadata: dict | None = None, attach: bool = False) -> None:
        super().__init__(name, namespace=namespace, start_parameter_services=False,
                         parameter_overrides=parameter_overrides or [])
        self.attach = attach
        out = self.declare_parameter('output', '').value
        if not out:
            raise ValueError('output = "" is not allowed: give the path of the .mcap file to write')
        self.topics_param = list(self.declare_parameter('topics', ['']).value or [])
        self.discover = bool(self.declare_parameter('discover', True).value)
        self.prefixes = list(self.declare_parameter('prefixes', DEFAULT_PREFIXES).value)
        if self.declare_parameter('record_images', False).value:      # 2 MB a frame: only when asked
            self.prefixes.append(IMAGE_PREFIX)
        self.reliable = bool(self.declare_parameter('reliable', True).value)
        self.depth = int(self.declare_parameter('depth', 1000).value)
        self.drain_s = declare_number(self, 'drain_s', 0.3)
        self.batch_s = declare_number(self, 'batch_s', 0.002)
        self.stats_path = self.declare_parameter('stats_path', '').value
        self.per_tick = [t for t in self.declare_parameter('per_tick_topics', ['']).value if t]
        meta_file = self.declare_parameter('metadata_file', '').value
        self.rec = McapRecorder(out, compression=self.declare_parameter('compression', 'zstd').value,
                                chunk_seconds=declare_number(self, 'chunk_seconds', 1.0))
        if meta_file:
            metadata = json.loads(Path(meta_file).read_text())
        if metadata is not None:
            self.rec.add_metadata('oddchain_run', metadata)
        self.extra_stats: dict = {}             # more for the stats record (``oddchain record``: how it joined)
        self.shm_ports = self._check_ports()
        self.subs: dict[str, object] = {}
        self._defs: dict[str, str] = {}
        self.stopping = False
        self.last_received: float | None = None     # time.monotonic() of the last message taken
        for item in self.topics_param:
            if item:
                topic, _, type_name = item.partition('=')
                # the changes made from outside (rare, and the analysis needs every one) always reliably
                self.add_topic(topic, type_name, reliable=self.reliable or topic == EVENTS_TOPIC,
                               latched=topic == EVENTS_TOPIC)
        self._last_discover = 0.0
        # Ready: every topic given at start has matched a publisher (their matched counts, not the
        # graph: a reader listed on the graph can still miss a writer's first samples, and one
        # vertex's topics were once not matched for the whole of a 2 s run).
        self._ready_pub = self.create_publisher(Empty, RECORDER_READY_TOPIC, latched_qos())
        self._given = list(self.subs)
        self.ready = False
        # It tells a lockstep bridge how far it has got, and that it leaves (sim_bridge.recorder_pace):
        # the run keeps behind it, whether it is the run's own or joined it.
        self._progress_pub = self.create_publisher(RecorderProgress, RECORDER_PROGRESS_TOPIC, progress_qos())
        self._leaving_pub = self.create_publisher(RecorderProgress, RECORDER_LEAVING_TOPIC, leaving_qos())
        self._progress_at = 0.0
        self._me = dict(recorder=self.get_fully_qualified_name(), host=socket.gethostname(), pid=os.getpid())

    def add_topic(self, topic: str, type_name: str, reliable: bool, latched: bool = False) -> None:
        """Record ``topic``; ``latched``: transient local (every publisher must offer it)."""
        if topic in self.subs:
            return
        if type_name not in self._defs:
            self._defs[type_name] = message_definition(type_name, find_msg)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self.rec.add_topic(topic, type_name, self._defs[type_name])
        # The callback is never called (no executor); the subscription is taken from directly.
        self.subs[topic] = self.create_subscription(msg_class(type_name), topic, lambda _m: None, qos, raw=True)

    def discover_topics(self) -> bool:
        added = False
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or not types or not any(topic.startswith(p) for p in self.prefixes):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
            latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
            try:
                # latched ones (the changes from outside, the calibration) reliably even in a realtime
                # run, as a late reader gets them only so
                self.add_topic(topic, types[0], reliable=reliable and (self.reliable or latched), latched=latched)
                added = True
            except (FileNotFoundError, ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warning(f'not recording {topic} ({types[0]}): {exc}')
                self.subs[topic] = None
        return added

    # ------------------------------------------------------------ the take loop
    def _take_ready(self, ready: set, by_pointer: dict) -> int:
        n = 0
        write = self.rec.write
        for ptr in ready:
            topic, sub = by_pointer[ptr]
            take, mtype = sub.handle.take_message, sub.msg_type
            while True:
                got = take(mtype, True)
                if got is None:
                    break
                data, info = got
                gid = info.get('publisher_gid')
                key = bytes(gid['data']) if gid else None
                write(topic, data, info.get('received_timestamp') or time.time_ns(),
                      info.get('source_timestamp') or 0, info.get('publication_sequence_number'), key)
                n += 1
        return n

    def spin(self, should_stop=None) -> None:
        """Take messages until asked to stop (``stopping``, or ``should_stop()`` true: asked between
        rounds, at least every 50 ms), then drain for ``drain_s``."""
        drain_until = None
        while True:
            live = [(t, s) for t, s in self.subs.items() if s is not None]
            with ExitStack() as stack:
                for _t, s in live:
                    stack.enter_context(s.handle)
                stack.enter_context(self.context.handle)
                ws = _rclpy.WaitSet(len(live), 0, 0, 0, 0, 0, self.context.handle)
                by_pointer = {s.handle.pointer: (t, s) for t, s in live}
                rebuild = False
                while not rebuild:
                    ws.clear_entities()
                    for _t, s in live:
                        ws.add_subscription(s.handle)
                    ws.wait(50_000_000)                        # 50 ms: signals and chunk time checks
                    ready = set(ws.get_ready_entities('subscription'))
                    got = self._take_ready(ready, by_pointer) if ready else 0
                    if got:
                        self.last_received = time.monotonic()
                        if self.batch_s > 0:
                            time.sleep(self.batch_s)           # let queues fill: fewer wait-set rounds
                    self.rec.poll()
                    if not self.ready and not self.attach:
                        self._check_ready()
                    self._say_progress()
                    if should_stop is not None and not self.stopping and should_stop():
                        self.stopping = True
                    now = time.monotonic()
                    if self.stopping:
                        if drain_until is None:
                            drain_until = now + self.drain_s
                        if now >= drain_until and (got == 0 or now >= drain_until + 1.0):
                            return
                        continue
                    if self.discover and now - self._last_discover > 0.5:
                        self._last_discover = now
                        rebuild = self.discover_topics()

    def _say_progress(self) -> None:
        """Publish the tick of the last state taken (RECORDER_PROGRESS_TOPIC), at most every
        PROGRESS_S."""
        now = time.monotonic()
        if now - self._progress_at < PROGRESS_S:
            return
        tick = self.state_tick('last')
        if tick is not None:
            self._progress_at = now
            self._progress_pub.publish(self._progress(tick))

    def _progress(self, tick: int):
        return RecorderProgress(tick=tick, **self._me)

    def say_leaving(self, timeout: float = LEAVING_ACK_S) -> bool:
        """Tell the bridge that this recorder stops (it no longer waits for it), and wait at most
        ``timeout`` for the acknowledgement; True when acknowledged (or no bridge listens)."""
        from rclpy.duration import Duration
        tick = self.state_tick('last')
        self._leaving_pub.publish(self._progress(-1 if tick is None else tick))
        return self._leaving_pub.wait_for_all_acked(Duration(seconds=timeout))

    def _check_ready(self) -> None:
        if all(self.subs[t].get_publisher_count() >= 1 for t in self._given):
            self.ready = True
            self._ready_pub.publish(Empty())
            self.get_logger().info(f'ready: {len(self._given)} topics matched')

    def state_tick(self, which: str = 'last') -> int | None:
        """The tick of the first or last recorded ChainState (the only decode we do)."""
        raw = (self.rec.last_data if which == 'last' else self.rec.first_data).get(STATE_TOPIC)
        if raw is None:
            return None
        from oddchain_msgs.msg import ChainState
        return int(deserialize_message(raw, ChainState).tick)

    def bridge_ticks(self) -> int | None:
        """Ticks the bridge completed, from the last recorded ChainState."""
        return self.state_tick('last')

    def tick_check(self) -> dict:
        """Per-tick topics against the bridge's tick count: messages missing anywhere in the run (for a
        recorder that joined late, the states missing between its first and last one)."""
        ticks = self.bridge_ticks()
        if ticks is not None and self.attach:
            first = self.state_tick('first')
            missing = (ticks - first + 1) - self.rec.stats[STATE_TOPIC].messages
            # Topics join as discovery matches them: the tick of each one's first message, and the tick
            # from which every per-tick topic is in the file.
            starts = {t: int(deserialize_message(raw, msg_class(self.rec.stats[t].type_name)).tick)
                      for t, raw in self.rec.first_data.items() if self.rec.stats[t].type_name in TICKED_TYPES}
            return {'first_tick': first, 'last_tick': ticks, 'missing_vs_ticks': max(0, missing),
                    'missing_by_topic': {STATE_TOPIC: missing} if missing > 0 else {},
                    'first_tick_by_topic': starts, 'all_topics_from_tick': max(starts.values())}
        if ticks is None or not self.per_tick:
            return {}
        missing = {t: ticks - self.rec.stats[t].messages for t in self.per_tick
                   if t in self.rec.stats and self.rec.stats[t].messages < ticks}
        return {'bridge_ticks': ticks, 'missing_vs_ticks': sum(missing.values()),
                'missing_by_topic': missing}

    def _check_ports(self) -> dict[str, int]:
        """The SHM ports this process listens on (port -> bytes), for the stats; a warning where one is
        too small for the queue its profile asks for (``use_recorder_profile``): a recorder held up
        for a moment then loses what overflows it. Two CI runs (2026-12-22) had a joined recorder,
        stopped 2.5 s, take ~512 samples (36 ticks) of its 200-tick backlog and lose the rest: it was
        on ports that killed processes had left (``dds_profile.remove_stale_ports``, now run first)."""
        ports = listening_ports()
        want = recorder_port_queue() or DEFAULT_PORT_QUEUE
        shallow = shallow_ports(ports, want) if single_host() else []
        if shallow:
            self.get_logger().warning(
                f'listening on SHM port(s) {shallow} of {[ports[p] for p in shallow]} bytes, too small for '
                f'{want} descriptors: a hold-up of the recorder can lose samples (README, Recordings)')
        return {str(p): size for p, size in sorted(ports.items())}

    def close(self) -> dict:
        """Say that it leaves (:meth:`say_leaving`), then write the stats and the file's end."""
        acked, t0 = False, time.monotonic()
        try:
            acked = self.say_leaving()
        except Exception as exc:      # a context a signal shut down: the file matters more
            self.get_logger().warning(f'could not say that it leaves: {type(exc).__name__}: {exc}')
        else:
            if not acked:
                self.get_logger().warning(f'the bridge did not acknowledge within {LEAVING_ACK_S:g} s that this '
                                          'recorder leaves (a lockstep run may take it for gone)')
        stats = self.rec.close({**self.tick_check(), 'shm_listen_ports': self.shm_ports, 'leaving_acknowledged': acked,
                                'leaving_ack_wait_s': round(time.monotonic() - t0, 3), **self.extra_stats})
        if self.stats_path:
            tmp = Path(self.stats_path).with_suffix('.tmp')
            tmp.write_text(json.dumps(stats, indent=1))
            tmp.replace(self.stats_path)
        lost = stats['lost'] + stats.get('missing_vs_ticks', 0)
        self.get_logger().info(f'recorded {stats["messages"]} messages on {len(stats["topics"])} topics '
                               f'to {stats["path"]}; lost {lost}')
        return stats


#: The recorder's DDS profile (``dds_profile``): no data sharing for its readers. With data sharing a
#: reader reads from the *writer's* pool, whose depth is the writer's (1 in the realtime control
#: loop), so a recorder a moment late loses samples; without it every sample is copied into the
#: reader's own deep history. Measured (N = 22 load at 10x): 12 387 samples lost with data sharing,
#: 338 without. On one host also a deep SHM listening port: ``ODDCHAIN_RECORDER_PORT_QUEUE``
#: descriptors (default 65 536, about 1 s of the N = 22 load at 10x; Fast DDS's default is 512).
PORT_QUEUE_DEFAULT = 65536


def recorder_port_queue() -> int:
    """The recorder's SHM port queue [descriptors]: ``$ODDCHAIN_RECORDER_PORT_QUEUE``, else
    :data:`PORT_QUEUE_DEFAULT` (0: Fast DDS's). ValueError, by name, for a bad value."""
    return env_count('ODDCHAIN_RECORDER_PORT_QUEUE', PORT_QUEUE_DEFAULT)


def use_recorder_profile(segment_bytes: int = 0) -> str:
    """The recorder's DDS profile (before ``rclpy.init``): readers without data sharing, a deep SHM
    port (``$ODDCHAIN_RECORDER_PORT_QUEUE``) with a long health check (``$ODDCHAIN_RECORDER_SHM_HEALTH_MS``,
    ``dds_profile.RECORDER_HEALTH_CHECK_MS``: a recorder held up for a few seconds keeps its port),
    writers with a short heartbeat (``dds_profile.RECORDER_HEARTBEAT_S``: the bridge acknowledges its
    leaving word within ~0.1 s)."""
    try:
        queue = recorder_port_queue()
        health = env_count('ODDCHAIN_RECORDER_SHM_HEALTH_MS', RECORDER_HEALTH_CHECK_MS)
        heartbeat = heartbeat_period(RECORDER_HEARTBEAT_S)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    remove_stale_ports()              # not a port a killed process left, with its small queue
    return use_profile(port_queue_capacity=queue, reader_data_sharing=False, segment_bytes=segment_bytes,
                       health_check_ms=health, with_run=True, heartbeat_s=heartbeat)


def main(args=None) -> None:
    stacks_on_signal()
    use_recorder_profile()
    use_rt_priority()                     # a run with rt_priority: keep up with the FIFO control loop
    # The handler goes in before rclpy starts: a signal during start-up (a launch stopped at once)
    # then ends the recorder cleanly too. It used to be installed after the node was built, so a
    # SIGINT while Fast DDS was creating the participant raised KeyboardInterrupt there, and the
    # recorder died without its footer and stats, or once hung in rclpy's shutdown (a CI run).
    stop_asked: list[int] = []
    node = None

    def stop(sig, _frame):
        stop_asked.append(sig)
        if node is not None:
            node.stopping = True
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RecorderNode()
        node.stopping = node.stopping or bool(stop_asked)
        node.spin()
    finally:
        if node is not None:
            node.close()
        shut_down_rclpy(node)
        end_process()


if __name__ == '__main__':
    main()
