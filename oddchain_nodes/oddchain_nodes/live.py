"""Talk to a running emulation from a second terminal: ``oddchain topic | node | param | kick``.

The package index has no ros2cli wheels (DESIGN.md), so these commands do, with rclpy and real DDS,
the few things a researcher would do with ``ros2`` while a run goes on (``./oddchain run ...
--transport dds``, lockstep or realtime):

* ``topic list``: every topic on the graph with its type and its publisher / subscriber counts;
* ``topic echo TOPIC [--count N] [--json]``: print its messages (``core.introspect.message_to_dict``);
* ``topic hz TOPIC [--window S]``: its rate over a window, from the receipt times;
* ``node list``: every node (the vertices are ``/chain/v00`` ..., the bridge ``/chain/bridge``);
* ``param list | get | set NODE ...``: a node's parameters through its parameter services (a vertex's
  ``ko`` set live takes effect at its next tick; what a vertex accepts: ``vertex_node``);
* ``kick VERTEX --dx DX --dy DY [--mode displacement|impulse]``: the bridge's ``/chain/kick`` service,
  the experimenters' hand (``oddchain_msgs/srv/Kick``);
* ``record OUT.mcap [--duration S]``: join the run with a recorder (what ``ros2 bag record`` does), from
  now until Ctrl-C, ``--duration`` or the end of the run (:func:`record`);
* ``vertex INDEX``: run a vertex that the run left out of its launch (``run --external-vertices``),
  as the launcher would have, from this terminal (:func:`vertex`);
* ``viz``: draw the chain for RViz2 / Foxglove (``visualization_msgs/MarkerArray`` on
  ``/chain/visualization``, ``viz_node``) until Ctrl-C, ``--duration`` or the end of the run (:func:`viz`).

How the pieces fit: each command starts rclpy with one node of its own (``/oddchain/live_PID``, no
parameter services, no rosout), waits up to ``--timeout`` for what it needs to appear on the graph
(a topic's publisher, a service), does its one thing and shuts down. It talks on the ROS_DOMAIN_ID of
its environment, as ros2cli does, so run it with the run's. Discovery stays on this machine
(``tools/in-env`` sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
QoS: ``echo`` and ``hz`` take the publishers' (``_subscribe``): reliable and transient local only
where every publisher is (``/chain/events`` then gives every change made so far), else best effort
and volatile, keep last 100; a topic of images gets the camera's shared-memory segment
(``dds_profile.IMAGE_SEGMENT_BYTES``), as the replay does.

Exit codes: 0 done; 1 nothing answered in time, or the node or the bridge refused (its reason is
printed); 2 a usage error (argparse).
"""
from __future__ import annotations

import json
import os
import sys
import time
from contextlib import contextmanager

from .core.introspect import message_to_dict, parse_value, rate_stats, to_yaml_block

#: How often the graph is polled while waiting for a topic or a service [s].
POLL_S = 0.05
#: A listing waits until the graph has not changed for this long [s] (discovery comes in bursts; on a
#: loaded 2-core machine one participant's endpoints once came over 0.5 s after its neighbours').
SETTLE_S = 1.0
#: ... and until this command has been on the domain for one announcement period of the run's
#: participants plus this margin [s]: it learns of most of them only from their periodic announcement
#: (dds_profile.ANNOUNCEMENT_S), so the graph can stand still for over SETTLE_S with participants still
#: unseen (a CI run, 2026-12-17: `node list` without 3 of a truss's 4 vertices, after 1 s of a still graph).
ANNOUNCEMENT_MARGIN_S = 0.5


class LiveError(Exception):
    """Nothing answered in time, or a node refused: one line for the user, exit 1."""


def _domain() -> str:
    return os.environ.get('ROS_DOMAIN_ID', '0')


@contextmanager
def _node(images: bool = False):
    import rclpy

    from .dds_profile import IMAGE_SEGMENT_BYTES, RUN_SEGMENT_BYTES, use_profile
    from .take_loop import shut_down_rclpy
    use_profile(segment_bytes=RUN_SEGMENT_BYTES + IMAGE_SEGMENT_BYTES if images else 0)   # and any announcement period
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'])
    try:
        node = rclpy.create_node(f'live_{os.getpid()}', namespace='/oddchain', start_parameter_services=False)
        yield node
    finally:
        shut_down_rclpy()                  # its signal handlers first: take_loop's note


def _spin_until(node, cond, timeout: float) -> bool:
    import rclpy
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() >= deadline:
            return False
        rclpy.spin_once(node, timeout_sec=POLL_S)
    return True


def _qualified(name: str, namespace: str) -> str:
    """A node's fully qualified name, e.g. /chain/v01."""
    return f'{namespace.rstrip("/")}/{name}'


def _own(node) -> str:
    return _qualified(node.get_name(), node.get_namespace())


def _topics(node) -> dict[str, str]:
    """topic -> type on the graph (its first type)."""
    return {name: types[0] for name, types in node.get_topic_names_and_types() if types}


def _wait_topic(node, topic: str, timeout: float) -> str:
    """The type of ``topic`` once a publisher of it is on the graph. The error names the nodes on the graph
    as well as the published topics: whether the publisher's node was found at all (once, in a CI run of
    2026-12-24, a command found none of the bridge's topics in 20 s, while another started with it did)."""
    if not _spin_until(node, lambda: topic in _topics(node) and node.count_publishers(topic) > 0, timeout):
        own = _own(node)
        others = sorted(t for t in _topics(node)
                        if any(_qualified(i.node_name, i.node_namespace) != own
                               for i in node.get_publishers_info_by_topic(t)))
        nodes = sorted(_others(node))
        raise LiveError(f'no publisher of {topic} on ROS_DOMAIN_ID={_domain()} within {timeout:g} s '
                        f'(nodes: {", ".join(nodes) if nodes else "none"}; '
                        f'published now: {", ".join(others) if others else "nothing: is a run going on?"})')
    return _topics(node)[topic]


def _others(node) -> set[str]:
    """The fully qualified names of the nodes on the graph, this command's own left out."""
    names = {_qualified(n, ns) for n, ns in node.get_node_names_and_namespaces()}
    return names - {_own(node)}


def _settle(node, timeout: float) -> None:
    """Discovery takes a moment: wait until other nodes are on the graph and the graph (its nodes, its
    topics and every topic's publishers and subscribers: a topic can be seen through one endpoint
    before the other) has not changed for SETTLE_S, and this node has been on the domain for one
    announcement period plus ANNOUNCEMENT_MARGIN_S (a LiveError after ``timeout`` with no other node;
    with other nodes, what has been found by then)."""
    import rclpy

    from .dds_profile import discovery_period
    last, stable_since = None, time.monotonic()
    heard_all = time.monotonic() + discovery_period() + ANNOUNCEMENT_MARGIN_S
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        others = _others(node)
        topics = sorted(_topics(node))
        size = (len(others), tuple((node.count_publishers(t), node.count_subscribers(t)) for t in topics))
        if size != last:
            last, stable_since = size, time.monotonic()
        elif others and time.monotonic() - stable_since > SETTLE_S and time.monotonic() >= heard_all:
            return
        rclpy.spin_once(node, timeout_sec=POLL_S)
    if not _others(node):
        raise LiveError(f'no node on ROS_DOMAIN_ID={_domain()} within {timeout:g} s: is a run going on '
                        '(./oddchain run NAME --transport dds)?')


# ------------------------------------------------------------------ topic
def topic_list(timeout: float) -> list[dict]:
    with _node() as node:
        _settle(node, timeout)
        return [{'topic': t, 'type': ty, 'publishers': node.count_publishers(t),
                 'subscribers': node.count_subscribers(t)}
                for t, ty in sorted(_topics(node).items())]


def _subscribe(node, topic: str, type_name: str, on_msg):
    """Subscribe with the publishers' QoS, as ros2 topic echo adapts it: reliable where every publisher
    is (else best effort, which matches both), transient local where every publisher keeps its last
    samples for late readers (``/chain/events``: every change made so far), else volatile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from .recorder_node import msg_class
    offered = [p.qos_profile for p in node.get_publishers_info_by_topic(topic)]
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    return node.create_subscription(msg_class(type_name), topic, on_msg, qos)


def topic_echo(topic: str, count: int, timeout: float, as_json: bool, full_arrays: bool, out=None) -> int:
    """Print ``count`` messages of ``topic`` (0: until Ctrl-C); returns how many were printed."""
    out = out or sys.stdout
    images = topic.startswith('/camera/image')
    printed = [0]
    with _node(images=images) as node:
        type_name = _wait_topic(node, topic, timeout)

        def on_msg(msg):
            if count and printed[0] >= count:
                return
            d = message_to_dict(msg, max_array=None if full_arrays else 64)
            out.write((json.dumps(d) if as_json else to_yaml_block(d) + '\n---') + '\n')
            out.flush()
            printed[0] += 1
        _subscribe(node, topic, type_name, on_msg)
        if not _spin_until(node, lambda: count and printed[0] >= count, timeout if count else float('inf')):
            if count:
                raise LiveError(f'{topic} ({type_name}) has a publisher but {printed[0]} of {count} messages '
                                f'came within {timeout:g} s')
    return printed[0]


def topic_hz(topic: str, window: float, timeout: float) -> dict:
    """The rate of ``topic`` over ``window`` seconds from the first message received."""
    times: list[float] = []
    with _node(images=topic.startswith('/camera/image')) as node:
        type_name = _wait_topic(node, topic, timeout)
        _subscribe(node, topic, type_name, lambda _m: times.append(time.monotonic()))
        if not _spin_until(node, lambda: times, timeout):
            raise LiveError(f'{topic} ({type_name}) has a publisher but no message came within {timeout:g} s')
        t_end = times[0] + window
        _spin_until(node, lambda: time.monotonic() >= t_end, window + 1.0)
    stats = rate_stats([t for t in times if t <= t_end], window)
    return dict(topic=topic, type=type_name, **stats)


# ------------------------------------------------------------------ node
def node_list(timeout: float) -> list[str]:
    with _node() as node:
        _settle(node, timeout)
        return sorted(_others(node))


# ------------------------------------------------------------------ param
def _param_client(node, target: str, timeout: float):
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=timeout):
        raise LiveError(f'node {target} has no parameter services on ROS_DOMAIN_ID={_domain()} within '
                        f'{timeout:g} s (./oddchain node list shows the nodes)')
    return client


def _wait(node, future, timeout: float, what: str):
    if not _spin_until(node, future.done, timeout):
        raise LiveError(f'{what}: no answer within {timeout:g} s')
    return future.result()


def param_list(target: str, timeout: float) -> dict:
    """Every parameter of ``target`` with its value."""
    from rclpy.parameter import parameter_value_to_python
    with _node() as node:
        client = _param_client(node, target, timeout)
        names = list(_wait(node, client.list_parameters(), timeout, f'{target} list_parameters').result.names)
        values = _wait(node, client.get_parameters(names), timeout, f'{target} get_parameters').values
        return {n: parameter_value_to_python(v) for n, v in sorted(zip(names, values))}


def param_get(target: str, name: str, timeout: float):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_value_to_python
    with _node() as node:
        client = _param_client(node, target, timeout)
        values = _wait(node, client.get_parameters([name]), timeout, f'{target} get_parameters').values
        if not values or values[0].type == ParameterType.PARAMETER_NOT_SET:
            raise LiveError(f'node {target} has no parameter {name!r}')
        return parameter_value_to_python(values[0])


def param_set(target: str, name: str, text: str, timeout: float):
    """Set ``name`` on ``target`` to ``text`` read as YAML (or as a number with a unit the parameter
    takes, ``0.01bit``: core/units.py); returns the value set."""
    from rclpy.parameter import Parameter
    from sim_bridge.physics.params import ParameterError
    from .core.units import suffixed
    try:
        value = suffixed(name, text)
    except ParameterError as exc:
        raise LiveError(str(exc)) from None
    if value is None:
        value = parse_value(text)
    with _node() as node:
        client = _param_client(node, target, timeout)
        res = _wait(node, client.set_parameters([Parameter(name, value=value)]), timeout,
                    f'{target} set_parameters').results[0]
        if not res.successful:
            raise LiveError(f'node {target} refused {name} = {value!r}: {res.reason or "no reason given"}')
    return value


# ------------------------------------------------------------------ kick
KICK_MODES = ('displacement', 'impulse')


def kick(vertex: int, dx: float, dy: float, mode: str, timeout: float) -> str:
    """Call the bridge's kick service; returns its message (empty when accepted without one)."""
    from oddchain_msgs.srv import Kick
    from sim_bridge.topics import KICK_SERVICE
    with _node() as node:
        client = node.create_client(Kick, KICK_SERVICE)
        if not client.wait_for_service(timeout_sec=timeout):
            raise LiveError(f'no bridge serves {KICK_SERVICE} on ROS_DOMAIN_ID={_domain()} within {timeout:g} s: '
                            'is a run going on (./oddchain run NAME --transport dds)?')
        req = Kick.Request(vertex=vertex, dx=dx, dy=dy,
                           mode=Kick.Request.DISPLACEMENT if mode == 'displacement' else Kick.Request.IMPULSE)
        resp = _wait(node, client.call_async(req), timeout, KICK_SERVICE)
        if not resp.accepted:
            raise LiveError(f'the bridge refused the kick: {resp.message}')
        return resp.message


# ------------------------------------------------------------------ record
#: [s] how long a recording that ended before the run's metadata came waits for it (a heartbeat period).
RUN_INFO_WAIT_S = 4.0
STOP_REASONS = ('interrupted', 'duration', 'run ended')

#: [s] nothing received for longer than this while the bridge was still there, and then the run ended:
#: the attached recorder had stopped receiving (its shared-memory port reset by Fast DDS's watchdog,
#: README Known gaps) or the bridge hung or was killed. A bridge that has ended its run waits at most
#: FLUSH_TIMEOUT_S (5 s) for its last samples to be acknowledged, sending nothing meanwhile, and it is
#: counted gone ``node_main.BRIDGE_GONE_S`` (1 s) after its writer went, once its process has shut
#: rclpy down. Measured (2026-12-21, a lockstep truss of 6000 ticks, healthy): 2.8 s from the last
#: message to the bridge seen gone, of which 16 ms from the last tick to the bridge's result file.
END_SILENCE_S = 8.0


def end_silence_problem(silent_s: float | None, last_tick: int | None) -> str:
    """What an attached recording whose run ended ``silent_s`` seconds after its last message must say
    ('' when that is how a run ends): the file may end before the run did, which the recorder cannot
    count (it does not know the run's last tick; ``run --record`` does, see
    ``dds_run.recording_against_run``)."""
    if silent_s is None or silent_s <= END_SILENCE_S:
        return ''
    at = f' (the last state recorded is tick {last_tick})' if last_tick is not None else ''
    return (f'nothing came for {silent_s:.1f} s before the run ended{at}: this recorder stopped receiving, '
            'or the bridge hung or was killed; the file may end before the run did (compare with the '
            "run's own summary)")


class _RunInfo:
    """The run's metadata, latched on /oddchain/run_info by its bridge. A late reader gets it once the
    bridge's participant and this one have discovered each other (up to ~3 s here: dds_profile.ANNOUNCEMENT_S),
    so the recorder starts at once and the metadata goes into the file when it comes."""

    def __init__(self, node) -> None:
        from std_msgs.msg import String

        from sim_bridge.topics import RUN_INFO_TOPIC, latched_qos
        self.node, self.value = node, None
        node.create_subscription(String, RUN_INFO_TOPIC, self._got, latched_qos())

    def _got(self, msg) -> None:
        if self.value is None:
            self.value = json.loads(msg.data)

    def poll(self) -> None:
        import rclpy
        rclpy.spin_once(self.node, timeout_sec=0.0)

    def wait(self, timeout: float) -> dict | None:
        _spin_until(self.node, lambda: self.value is not None, timeout)
        return self.value


class _Until:
    """When a process that joined a run stops (``record``, ``viz``): at Ctrl-C (``stop_asked`` not
    empty), after ``duration`` s of wall-clock time (0: never) or once the bridge's /chain/state
    writer has gone (``node_main.Departure``: the run ended). ``reason(node)`` gives one of
    STOP_REASONS, or '' to go on; ``after`` the seconds from the start to the stop."""

    def __init__(self, duration: float, stop_asked: list) -> None:
        from .node_main import Departure
        self.duration, self.stop_asked = duration, stop_asked
        self.t0 = time.monotonic()
        self.bridge = Departure(present_now=True)          # the command saw it before it started
        self.why, self.after = '', None

    def reason(self, node) -> str:
        from sim_bridge.topics import STATE_TOPIC
        if self.why:
            return self.why
        now = time.monotonic()
        gone = self.bridge.gone(node.count_publishers(STATE_TOPIC) > 0)
        if self.stop_asked:
            self.why = 'interrupted'
        elif self.duration and now - self.t0 >= self.duration:
            self.why = 'duration'
        elif gone:
            self.why = 'run ended'
        if self.why:
            self.after = now - self.t0
        return self.why


class _StopWhen(_Until):
    """Asked by the recorder between rounds (``RecorderNode.spin``): stop as :class:`_Until` says;
    meanwhile it puts the run's metadata into the file when it comes and calls ``progress`` once a
    second."""

    def __init__(self, rec, info: _RunInfo, duration: float, stop_asked: list, progress=None) -> None:
        super().__init__(duration, stop_asked)
        self.rec, self.info, self.progress = rec, info, progress
        self.shown = self.t0
        self.meta = False

    def take_run_info(self) -> None:
        if not self.meta and self.info.value is not None:
            self.rec.rec.add_metadata('oddchain_run', self.info.value)
            self.meta = True

    def __call__(self) -> bool:
        if not self.meta:
            self.info.poll()
            self.take_run_info()
        stop = bool(self.reason(self.rec))
        now = time.monotonic()
        if self.progress is not None and now - self.shown >= 1.0:
            self.shown = now
            self.progress(now - self.t0, self.rec.rec.summary(), _sim_time(self.rec))
        return stop


def record(out, duration: float = 0.0, timeout: float = 5.0, images: bool = False, compression: str = 'zstd',
           chunk_seconds: float = 1.0, progress=None) -> dict:
    """Record the run going on to the MCAP file ``out`` until Ctrl-C (SIGINT or SIGTERM), ``duration``
    seconds of wall-clock time (0: no limit) or the end of the run; returns the recorder's stats with
    ``stopped_because`` (one of STOP_REASONS).

    How it fits: once the bridge's ``/chain/state`` is on the graph, the recorder node of the run's own
    ``--record`` (:class:`recorder_node.RecorderNode`, ``attach``) is built in this process and takes
    every topic under the chain's prefixes as it appears, with the publishers' QoS: reliable where
    every publisher is (all in a lockstep run; in a realtime one the state and the clock, while the
    control loop is best effort), and transient local where every publisher is (the changes from
    outside and the camera's calibration: those made before it joined are in the file too). The run's metadata comes from the bridge
    (``/oddchain/run_info``) and is written as the ``oddchain_run`` record when it arrives. The file has
    the layout ``run --record`` writes, so ``analyze``, ``info``, ``replay`` and ``render`` read it.
    Like the run's own, it says how far it has got and that it leaves, and a lockstep run keeps
    behind it (``sim_bridge.recorder_pace``): held up for seconds, it loses nothing.
    ``progress(elapsed_s, stats_summary, sim_time_s)`` is called about once a second."""
    import signal

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from sim_bridge.topics import RUN_INFO_TOPIC, STATE_TOPIC

    from .dds_profile import IMAGE_SEGMENT_BYTES, RUN_SEGMENT_BYTES
    from .recorder_node import DEFAULT_PREFIXES, IMAGE_PREFIX, RecorderNode, use_recorder_profile
    stop_asked: list[int] = []
    old = {s: signal.signal(s, lambda sig, _f: stop_asked.append(sig)) for s in (signal.SIGINT, signal.SIGTERM)}
    use_recorder_profile(segment_bytes=RUN_SEGMENT_BYTES + IMAGE_SEGMENT_BYTES if images else 0)
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'], signal_handler_options=SignalHandlerOptions.NO)
    rec = None
    try:
        probe = rclpy.create_node(f'record_{os.getpid()}_info', namespace='/oddchain', start_parameter_services=False)
        info = _RunInfo(probe)
        if not _spin_until(probe, lambda: probe.count_publishers(STATE_TOPIC) > 0 or stop_asked, timeout):
            raise LiveError(f'no run on ROS_DOMAIN_ID={_domain()} within {timeout:g} s: nothing publishes '
                            f'{STATE_TOPIC} (is a run going on: ./oddchain run NAME --transport dds?)')
        prefixes = DEFAULT_PREFIXES + ([IMAGE_PREFIX] if images else [])
        params = [Parameter('output', value=str(out)), Parameter('discover', value=True),
                  Parameter('prefixes', value=prefixes), Parameter('compression', value=compression),
                  Parameter('chunk_seconds', value=float(chunk_seconds))]
        rec = RecorderNode(f'record_{os.getpid()}', '/oddchain', params, attach=True)
        rec.get_logger().set_level(rclpy.logging.LoggingSeverity.WARN)     # the command prints the summary
        stop = _StopWhen(rec, info, duration, stop_asked, progress)
        while not rec.subs and not stop():                # a wait set needs one subscription
            rec.discover_topics()
            time.sleep(POLL_S)
        if rec.subs:
            rec.spin(stop)
        if not stop.meta:                                  # it ended before the metadata came: wait a little
            info.wait(RUN_INFO_WAIT_S)
            stop.take_run_info()
        rec.extra_stats = {'attached': True, 'stopped_because': stop.why or 'interrupted',
                           'ros_domain_id': _domain(), 'stopped_after_s': stop.after}
        if stop.why == 'run ended' and rec.last_received is not None and stop.bridge.seen is not None:
            silent = max(0.0, stop.bridge.seen - rec.last_received)      # the bridge there, nothing coming
            rec.extra_stats['silent_before_end_s'] = round(silent, 3)
            problem = end_silence_problem(silent, rec.bridge_ticks())
            if problem:
                rec.extra_stats['problem'] = problem
        if not stop.meta:
            rec.extra_stats['run_metadata'] = f'missing: nothing came on {RUN_INFO_TOPIC}'
        return rec.close()
    finally:
        if rec is not None:
            rec.rec.close()          # a no-op after close(); an error above still gets its footer
        from .take_loop import shut_down_rclpy
        shut_down_rclpy(rec)
        for s, h in old.items():
            signal.signal(s, h)


# ------------------------------------------------------------------ viz
def viz(rate: float, frame_id: str, duration: float = 0.0, timeout: float = 5.0, say=print) -> dict:
    """Draw the run going on (or a replay) for RViz2 and Foxglove: the viz node (``viz_node.VizNode``:
    ``visualization_msgs/MarkerArray`` on ``/chain/visualization``) in this process, from once the
    bridge's ``/chain/state`` is on the graph until Ctrl-C (SIGINT or SIGTERM), ``duration`` s of
    wall-clock time (0: no limit) or the end of the run (its state writer gone,
    ``node_main.Departure``). Returns ``published`` (marker arrays), ``scene`` (whether the run's
    metadata came), ``stopped_because`` and ``stopped_after_s``."""
    import signal

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from sim_bridge.topics import STATE_TOPIC

    from .dds_profile import use_profile
    from .viz_node import VIZ_TOPIC, VizNode
    stop_asked: list[int] = []
    old = {s: signal.signal(s, lambda sig, _f: stop_asked.append(sig)) for s in (signal.SIGINT, signal.SIGTERM)}
    use_profile()                 # the announcement period, where asked for (dds_profile.ANNOUNCEMENT_S)
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'], signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = VizNode(f'viz_{os.getpid()}', '/oddchain', [Parameter('rate', value=float(rate)),
                                                          Parameter('frame_id', value=str(frame_id))])
        if not _spin_until(node, lambda: node.count_publishers(STATE_TOPIC) > 0 or stop_asked, timeout):
            raise LiveError(f'no run on ROS_DOMAIN_ID={_domain()} within {timeout:g} s: nothing publishes '
                            f'{STATE_TOPIC} (is a run or a replay going on?)')
        say(f'drawing the chain on {VIZ_TOPIC} (visualization_msgs/MarkerArray, frame {frame_id!r}) at up to '
            f'{rate:g} Hz; in RViz2: fixed frame {frame_id!r}, add a MarkerArray display of {VIZ_TOPIC}. '
            'Ctrl-C stops')
        until = _Until(duration, stop_asked)
        while not until.reason(node):
            rclpy.spin_once(node, timeout_sec=POLL_S)
        return {'published': node.published, 'scene': node.have_scene, 'stopped_because': until.why,
                'stopped_after_s': until.after}
    finally:
        from .take_loop import shut_down_rclpy
        shut_down_rclpy()
        for s, h in old.items():
            signal.signal(s, h)


# ------------------------------------------------------------------ vertex
#: What ``vertex --set`` may change: what a vertex holds by itself (its law and its gains). The bridge,
#: the other vertices and the run's analysis keep the run's values (the bridge clamps at its tau_max).
VERTEX_SET_KEYS = ('ko', 'tau_max', 'digital_stiffness', 'controller', 'controller_args')


def vertex(index: int, timeout: float, say=print, overrides: dict | None = None) -> int:
    """Run vertex ``index`` of the run going on, which left it out of its launch
    (``run --external-vertices``): the vertex node the launcher would have started (``dds_run.vertex_specs``
    of the run's scenario, overrides and clock, from ``/oddchain/run_info``; ``overrides`` of
    VERTEX_SET_KEYS for this vertex alone on top), in a child process of this one, with
    ``exit_with_bridge`` so that it ends with the run. Returns its exit code."""
    from sim_bridge.physics import ParameterError
    bad = sorted(set(overrides or {}) - set(VERTEX_SET_KEYS))
    if bad:
        raise ParameterError(f'--set {bad[0]} is not allowed here: a vertex on its own takes only '
                             f'{", ".join(VERTEX_SET_KEYS)} (the rest is the run\'s)')
    import shutil
    import signal
    import subprocess
    import tempfile
    from pathlib import Path

    import rclpy

    from .core.scenario import load
    from .dds_profile import use_profile
    from .dds_run import vertex_specs
    from .take_loop import shut_down_rclpy
    use_profile()                                      # the vertex started below writes its own
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'])
    try:
        node = rclpy.create_node(f'vertex_{os.getpid()}_info', namespace='/oddchain', start_parameter_services=False)
        meta = _RunInfo(node).wait(timeout)
    finally:
        shut_down_rclpy()
    if meta is None:
        raise LiveError(f'no run on ROS_DOMAIN_ID={_domain()} within {timeout:g} s (start it first: ./oddchain run '
                        f'NAME --external-vertices {index})')
    external = meta.get('external_vertices') or []
    if index not in external:
        raise LiveError(f'vertex {index} is not allowed: the run on ROS_DOMAIN_ID={_domain()} starts it itself (its '
                        f'external vertices: {external or "none"}; leave one out with ./oddchain run NAME '
                        f'--external-vertices {index})')
    scn = load(meta.get('scenario_source') or meta['scenario'], {**(meta.get('overrides') or {}), **(overrides or {})})
    work = Path(tempfile.mkdtemp(prefix='oddchain-vertex-'))
    try:
        spec = vertex_specs(scn, meta['clock'], recorders=int(meta.get('recorders', 0)), work=work)[index]
        own = f' with {", ".join(f"{k}={v}" for k, v in overrides.items())} for it alone' if overrides else ''
        say(f'vertex {index} of {scn.name} ({meta["clock"]}) on ROS_DOMAIN_ID={_domain()}{own}: joining the run; it '
            'ends with the run (Ctrl-C stops it sooner)')
        proc = subprocess.Popen(spec.cmd + ['-p', 'exit_with_bridge:=true'])
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C reaches the vertex too: it ends, then we do
        try:
            return proc.wait()
        finally:
            signal.signal(signal.SIGINT, old)
            if proc.poll() is None:
                proc.terminate()
                proc.wait()
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _sim_time(rec) -> float | None:
    from sim_bridge.topics import STATE_TOPIC
    raw = rec.rec.last_data.get(STATE_TOPIC)
    if raw is None:
        return None
    from oddchain_msgs.msg import ChainState
    from rclpy.serialization import deserialize_message
    return float(deserialize_message(raw, ChainState).sim_time)


# ------------------------------------------------------------------ command line
def add_parsers(sub) -> None:
    """The ``topic``, ``node``, ``param`` and ``kick`` subcommands of ``oddchain``."""
    def timeout_arg(p, default=5.0, what='the topic, node or service to answer'):
        p.add_argument('--timeout', type=float, default=default, metavar='S',
                       help=f'wait at most S seconds for {what} (default {default:g})')

    listing = ('discovery to find the run (a listing ends once the graph has been still for 1 s and one '
               'announcement period, 3 s by default, has passed)')

    tp = sub.add_parser('topic', help='list, echo or measure the rate of the topics of a running emulation',
                        description='Topics of a running emulation on this ROS_DOMAIN_ID (what ros2 topic does; '
                        'no ros2cli wheels here).')
    tsub = tp.add_subparsers(dest='action', metavar='ACTION', required=True)
    tl = tsub.add_parser('list', help='every topic with its type and publisher / subscriber counts')
    tl.add_argument('--json', action='store_true', help='print one JSON list')
    timeout_arg(tl, 5.0, listing)
    te = tsub.add_parser('echo', help="print a topic's messages")
    te.add_argument('topic')
    te.add_argument('--count', type=int, default=0, metavar='N', help='stop after N messages (default 0: until Ctrl-C)')
    te.add_argument('--json', action='store_true', help='one JSON object per message and line')
    te.add_argument('--full-arrays', action='store_true',
                    help='print every element of long arrays (default: an array over 64 elements is shown as <type[length]>)')
    timeout_arg(te)
    th = tsub.add_parser('hz', help="a topic's rate over a window")
    th.add_argument('topic')
    th.add_argument('--window', type=float, default=2.0, metavar='S', help='listen this long [s] (default 2)')
    th.add_argument('--json', action='store_true', help='print one JSON object')
    timeout_arg(th)
    tp.set_defaults(func=main_args)

    nd = sub.add_parser('node', help='list the nodes of a running emulation',
                        description='Nodes of a running emulation on this ROS_DOMAIN_ID (what ros2 node list does).')
    nsub = nd.add_subparsers(dest='action', metavar='ACTION', required=True)
    nl = nsub.add_parser('list', help='every node on the graph')
    nl.add_argument('--json', action='store_true', help='print one JSON list')
    timeout_arg(nl, 5.0, listing)
    nd.set_defaults(func=main_args)

    pp = sub.add_parser('param', help="list, get or set a running node's parameters (a vertex's ko, live)",
                        description="A running node's parameters through its parameter services (what ros2 param "
                        'does). The bridge (/chain/bridge) takes ko, tau_max, digital_stiffness and strain live '
                        'for the whole chain: from its next tick in every vertex, its own torque clamp and the '
                        'engine, recorded on /chain/events, as a scenario\'s scheduled set. A vertex (/chain/v00 '
                        '...) takes ko, tau_max, digital_stiffness, enabled, control_rate, theta0 and '
                        'neighbor_timeout live for itself alone, from its next tick; the bridge then keeps '
                        "clamping its torques at the run's tau_max.")
    psub = pp.add_subparsers(dest='action', metavar='ACTION', required=True)
    pl = psub.add_parser('list', help="every parameter of NODE and its value")
    pl.add_argument('node', help='fully qualified node name, e.g. /chain/v03')
    pl.add_argument('--json', action='store_true', help='print one JSON object')
    timeout_arg(pl)
    pg = psub.add_parser('get', help='one parameter of NODE')
    pg.add_argument('node')
    pg.add_argument('name')
    timeout_arg(pg)
    ps = psub.add_parser('set', help='set one parameter of NODE (VALUE read as YAML: 0.01, 3, true, [1, 2], text; '
                          'ko and digital_stiffness also in bits: 0.01bit, sent as 0.00846 N m/rad)')
    ps.add_argument('node')
    ps.add_argument('name')
    ps.add_argument('value')
    timeout_arg(ps)
    pp.set_defaults(func=main_args)

    kk = sub.add_parser('kick', help="perturb one vertex of a running emulation (the bridge's /chain/kick service)",
                        description='Perturb one vertex of a running emulation, as the experimenters do by hand: '
                        'move it by (dx, dy) [m] (displacement) or give it a momentum (dx, dy) [N s] (impulse, '
                        'inertial chains only). The bridge applies it at its next physics step.')
    kk.add_argument('vertex', type=int, help='vertex index, 0-based')
    kk.add_argument('--dx', type=float, default=0.0, help='x component [m] or [N s] (default 0)')
    kk.add_argument('--dy', type=float, default=0.0, help='y component [m] or [N s] (default 0)')
    kk.add_argument('--mode', choices=KICK_MODES, default='displacement', help='default displacement')
    timeout_arg(kk)
    kk.set_defaults(func=main_args)

    from sim_bridge.recorder_pace import RECORDER_LAG_TICKS, RECORDER_WAIT_S

    from .core.mcap_io import COMPRESSIONS
    rc = sub.add_parser('record', help='record a running emulation to MCAP from now on (what ros2 bag record does)',
                        description='Join a running emulation on this ROS_DOMAIN_ID with a recorder and write every '
                        'chain topic to OUT.mcap (the layout of run --record: analyze, info, replay and render read it), '
                        "with the run's metadata from its bridge, until Ctrl-C (exit 0), --duration or the end of "
                        'the run. The changes made to the run before it joined (/chain/events) are in the file too. '
                        f'A lockstep run keeps within {RECORDER_LAG_TICKS} ticks of this recorder from its first '
                        'message on: it waits while the recorder is behind, so a recorder held up loses nothing (it '
                        f'stops waiting for one that is gone, and gives up on one that gets no further for '
                        f'{RECORDER_WAIT_S:g} s).')
    rc.add_argument('output', metavar='OUT.mcap')
    rc.add_argument('--duration', type=float, default=0.0, metavar='S',
                    help='stop after S seconds of wall-clock time (default 0: at Ctrl-C or when the run ends)')
    rc.add_argument('--images', action='store_true', help='also record the camera images (2 MB a frame)')
    rc.add_argument('--compression', choices=COMPRESSIONS, default='zstd', help='chunk compression (default zstd)')
    rc.add_argument('--chunk-seconds', type=float, default=1.0, metavar='S',
                    help='close a chunk every S seconds: at most this much is lost on SIGKILL (default 1)')
    rc.add_argument('--json', action='store_true', help="print the recorder's stats as one JSON object")
    timeout_arg(rc, what="the run's /chain/state to appear")
    rc.set_defaults(func=main_args)

    from sim_bridge.topic_names import VIZ_FRAME, VIZ_RATE_HZ
    vz = sub.add_parser('viz', help='draw a running emulation or a replay for RViz2 / Foxglove (MarkerArray)',
                        description='Draw the chain of the run (or replay) going on on this ROS_DOMAIN_ID as '
                        'visualization_msgs/MarkerArray on /chain/visualization, for RViz2 or Foxglove: the bonds, '
                        'the vertices coloured by their torque (blue -tau_max, grey 0, red +tau_max; dark grey: no '
                        'motor), the ground line and obstacles, the time. Until Ctrl-C, --duration or the end of '
                        'the run. A recorder (run --record, record) records the markers too.')
    vz.add_argument('--rate', type=float, default=VIZ_RATE_HZ, metavar='HZ',
                    help=f'draw at most HZ times a second of wall-clock time (default {VIZ_RATE_HZ:g})')
    vz.add_argument('--frame', default=VIZ_FRAME, metavar='ID',
                    help=f"the markers' frame id: the table plane (default {VIZ_FRAME!r}, RViz2's default fixed frame)")
    vz.add_argument('--duration', type=float, default=0.0, metavar='S',
                    help='stop after S seconds of wall-clock time (default 0: at Ctrl-C or when the run ends)')
    vz.add_argument('--json', action='store_true', help='print the summary as one JSON object')
    timeout_arg(vz, what="the run's /chain/state to appear")
    vz.set_defaults(func=main_args)

    vx = sub.add_parser('vertex', help='run a vertex that a run left out of its launch (run --external-vertices)',
                        description='Run vertex INDEX of the run going on on this ROS_DOMAIN_ID, which the run left '
                        'out of its launch (./oddchain run NAME --external-vertices INDEX): the vertex node the '
                        "launcher would have started, with the run's scenario, settings and clock. It ends with "
                        'the run (Ctrl-C stops it sooner). A node of your own, or hardware, can take its place '
                        '(README, External vertices).')
    vx.add_argument('index', type=int, metavar='INDEX', help='vertex index, 0-based')
    vx.add_argument('--set', action='append', metavar='KEY=VALUE',
                    help=f'for this vertex alone: one of {", ".join(VERTEX_SET_KEYS)} (SI units; a defect, '
                    'another law at one vertex); the bridge, the other vertices and the analysis keep the run\'s')
    timeout_arg(vx, 30.0, "the run's description (/oddchain/run_info)")
    vx.set_defaults(func=main_args)


def _main_record(args) -> int:
    from sim_bridge.physics import ParameterError

    from .cli import record_path
    try:
        out = record_path(args.output, 'OUT')
    except ParameterError as exc:
        print(f'oddchain record: {exc}', file=sys.stderr)
        return 2
    for name, v, zero_ok in (('--duration', args.duration, True), ('--chunk-seconds', args.chunk_seconds, False)):
        if not (v >= 0 if zero_ok else v > 0) or v != v:
            print(f'oddchain record: {name} = {v} is not allowed: {">= 0" if zero_ok else "> 0"} [s]', file=sys.stderr)
            return 2
    tty = sys.stderr.isatty() and not args.json

    def progress(elapsed, summary, sim_t):
        at = f', run at t = {sim_t:.1f} s' if sim_t is not None else ''
        print(f'\r  recording {elapsed:6.1f} s: {summary["messages"]} messages on {len(summary["topics"])} topics'
              f'{at}  (Ctrl-C stops)', end='', file=sys.stderr, flush=True)
    stats = record(out, args.duration, args.timeout, args.images, args.compression, args.chunk_seconds,
                   progress if tty else None)
    if tty:
        print(file=sys.stderr)
    if args.json:
        print(json.dumps(stats, default=str))
    else:
        lost = stats.get('lost', 0) + stats.get('missing_vs_ticks', 0)
        ticks = (f', ticks {stats["first_tick"]}-{stats["last_tick"]}, every topic from tick '
                 f'{stats["all_topics_from_tick"]}' if 'first_tick' in stats else '')
        print(f'recorded {stats["messages"]} messages on {len(stats["topics"])} topics to {out} '
              f'({stats["bytes"] / 1e6:.2f} MB of messages{ticks}); lost {lost}; stopped: {stats["stopped_because"]}')
        print(f'  ./oddchain analyze {out}   ./oddchain info {out}')
    if stats.get('problem'):
        print(f'  warning: {stats["problem"]}', file=sys.stderr)
    return 0


def _print_rows(rows: list[dict]) -> None:
    width = max((len(r['topic']) for r in rows), default=5)
    for r in rows:
        print(f'{r["topic"]:{width}s}  {r["type"]:34s} {r["publishers"]} pub  {r["subscribers"]} sub')


def main_args(args) -> int:
    cmd = args.command
    if getattr(args, 'timeout', 1.0) <= 0:
        print(f'oddchain {cmd}: --timeout = {args.timeout} is not allowed: > 0', file=sys.stderr)
        return 2
    try:
        if cmd == 'record':
            return _main_record(args)
        if cmd == 'viz':
            for name, v, ok, allowed in (('--rate', args.rate, 0 < args.rate <= 1000, 'in (0, 1000] Hz'),
                                         ('--duration', args.duration, args.duration >= 0, '>= 0 [s]')):
                if not ok:
                    print(f'oddchain viz: {name} = {v} is not allowed: {allowed}', file=sys.stderr)
                    return 2
            s = viz(args.rate, args.frame, args.duration, args.timeout,
                    lambda line: print(line, file=sys.stderr, flush=True))
            print(json.dumps(s) if args.json else
                  f'drew {s["published"]} marker arrays in {s["stopped_after_s"]:.1f} s; stopped: {s["stopped_because"]}')
            return 0
        if cmd == 'vertex':
            if args.index < 0:
                print(f'oddchain vertex: INDEX = {args.index} is not allowed: >= 0', file=sys.stderr)
                return 2
            from .core.scenario import parse_set
            return vertex(args.index, args.timeout, lambda line: print(line, file=sys.stderr, flush=True),
                          parse_set(args.set or []))
        if cmd == 'kick':
            if args.vertex < 0:
                print(f'oddchain kick: VERTEX = {args.vertex} is not allowed: >= 0', file=sys.stderr)
                return 2
            msg = kick(args.vertex, args.dx, args.dy, args.mode, args.timeout)
            print(f'kicked vertex {args.vertex} ({args.mode} dx={args.dx:g}, dy={args.dy:g})' + (f': {msg}' if msg else ''))
        elif cmd == 'topic' and args.action == 'list':
            rows = topic_list(args.timeout)
            if args.json:
                print(json.dumps(rows))
            else:
                _print_rows(rows)
        elif cmd == 'topic' and args.action == 'echo':
            if args.count < 0:
                print(f'oddchain topic echo: --count = {args.count} is not allowed: >= 0', file=sys.stderr)
                return 2
            topic_echo(args.topic, args.count, args.timeout, args.json, args.full_arrays)
        elif cmd == 'topic' and args.action == 'hz':
            if not args.window > 0:
                print(f'oddchain topic hz: --window = {args.window} is not allowed: > 0', file=sys.stderr)
                return 2
            s = topic_hz(args.topic, args.window, args.timeout)
            print(json.dumps(s) if args.json else
                  f'{s["topic"]}: average rate {s["rate_hz"]:.2f} Hz over {s["window_s"]:g} s ({s["count"]} messages); '
                  f'intervals min {s["min_s"] * 1e3:.2f} ms, max {s["max_s"] * 1e3:.2f} ms, std {s["std_s"] * 1e3:.2f} ms')
        elif cmd == 'node':
            names = node_list(args.timeout)
            print(json.dumps(names) if args.json else '\n'.join(names))
        elif cmd == 'param' and args.action == 'list':
            values = param_list(args.node, args.timeout)
            print(json.dumps(values) if args.json else '\n'.join(f'  {k}: {v!r}' for k, v in values.items()))
        elif cmd == 'param' and args.action == 'get':
            print(json.dumps(param_get(args.node, args.name, args.timeout)))
        elif cmd == 'param' and args.action == 'set':
            v = param_set(args.node, args.name, args.value, args.timeout)
            print(f'set {args.node} {args.name} = {v!r}')
    except (LiveError, ValueError) as exc:
        print(f'oddchain {cmd}: {exc}', file=sys.stderr)
        return 1
    return 0
