"""The bridge: the real world of the emulated chain, a thin ROS shell around the physics engine.

Per control tick it publishes every hinged vertex's encoder reading (quantised like a real absolute
encoder), collects the motor torques, integrates the chain with zero-order hold and publishes the
ground-truth state and /clock. The world's side of a tick (schedule, quantisation, clamping,
recording) is the same :class:`oddchain_nodes.core.local_run.TickLoop` that the local transport uses,
so a lockstep DDS run reproduces the local run exactly.

* lockstep: tick n -> n+1 only once every enabled vertex has answered for tick n. After
  ``tick_resend`` without every answer the tick's readings go out again (tick_resends; the vertices
  answer a repeated reading with the same torque), so that one lost sample costs that long, not a
  heartbeat period. A vertex that does not answer within ``tick_timeout`` is counted
  (tick_timeouts), its motor torque is zeroed (a watchdog event) and it is not waited for again
  until it answers (a respawned vertex rejoins). The run also keeps within RECORDER_LAG_TICKS of the
  slowest of its recorders, the run's own and any that joined (:mod:`sim_bridge.recorder_pace`;
  ``recorder_waits`` in the result).
* realtime: wall-clock ticks at 1/control_period; a vertex whose last command is older than
  ``watchdog_timeout`` gets torque 0 (watchdog event). Latency = receipt time of a torque - stamp of
  the encoder reading it was computed from; torques take effect at the next physics tick.
* Scheduled ``set`` events of ko / tau_max / digital_stiffness are pushed to every vertex through
  its parameter service before the tick starts (lockstep: the tick waits for the answers), as the
  paper's experiment changes ko live; strain changes act on the engine directly.
* Changes from outside while the run goes on (``oddchain kick``, ``oddchain param set /chain/bridge
  ko 0.01``; ``oddchain_nodes.live``): a kick through ``/chain/kick`` (checked when it comes:
  the service answers why not) and a set of the bridge's parameters ``ko``, ``tau_max``,
  ``digital_stiffness``, ``strain`` (checked as a schedule's ``set`` is) are applied at the start of
  the next tick exactly as scheduled ones (the kick to the engine; the set to the vertices, the live
  bound, the engine), so a lockstep run with them equals a local run with them scheduled. Each is published on
  ``/chain/events`` (``RunEvent``; recorded) and kept in ``live_events``, and the run's analysis
  counts it as part of the schedule (a kick recovery, a saturation against the tau_max in force).
  A scheduled set also updates the bridge's parameters, so ``param get /chain/bridge ko`` is the
  live value.
* Incoming torques are clamped to the live +-tau_max (the scenario's, or the last scheduled one's;
  in realtime a torque computed before a scheduled lowering can arrive after it and is clamped and
  counted), non-finite ones and ones naming another vertex are
  dropped; each kind is counted and logged once.

What the run is goes out once, latched, on ``/oddchain/run_info`` (``run_info_file``, the launcher's
``run_metadata``; without one the bridge describes its scenario itself), for ``oddchain record``.

Parameters: scenario (name or path), overrides_file (JSON of --set values), clock, result_path,
run_info_file, start_timeout, wait_for_recorder, wait_for_camera, state_listeners (tick 0 waits for that many extra
/chain/state subscribers), spin (``waitset``: the torque subscriptions are taken from the bridge's
own wait set, :mod:`oddchain_nodes.take_loop`; ``executor``: spin_once of a SingleThreadedExecutor,
the naive design). At the end the bridge writes ``result_path`` (JSON) and ``result_path``.npz (the
recorded trajectory). Then, unless a signal stopped the run, it waits until every matched reader has
acknowledged its last reliable samples (state and clock, and, when the run is recorded, the readings
of the vertices still there; at most ``FLUSH_TIMEOUT_S``): a writer's samples die with its process,
and a recorder a moment behind used to miss the last state (a loaded machine, 1 run in ~20). Topics
still unacknowledged then go into the JSON (``unacknowledged_topics``), and it exits 0 (``end_run``).
"""
from __future__ import annotations

import json
import math
import os
import socket
import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.subscription import RCLError
from rclpy.node import Node
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue, SetParametersResult
from rclpy.parameter import Parameter as RclpyParameter
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock

from oddchain_msgs.msg import ChainState, EncoderReading, RecorderProgress, RunEvent, TorqueCommand
from oddchain_msgs.srv import Kick
from sim_bridge.encoder import counts_to_angle
from sim_bridge.physics import ParameterError, SimulationDiverged
from sim_bridge.progress import ProgressFile
from sim_bridge.recorder_pace import RECORDER_LAG_TICKS, RECORDER_WAIT_S, RecorderPace, process_alive
from sim_bridge.ros_params import declare_number, number_or_none
from sim_bridge.stamps import seconds, time_msg
from sim_bridge.topics import (EVENTS_TOPIC, KICK_SERVICE, NAMESPACE, RECORDER_LEAVING_TOPIC, RECORDER_PROGRESS_TOPIC,
                               RECORDER_READY_TOPIC, RUN_INFO_TOPIC, RUN_RECORDER_NODE, STATE_TOPIC, angle_topic,
                               control_qos, encoder_topic, events_qos, latched_qos, leaving_qos, progress_qos, state_qos,
                               torque_topic, vertex_name)


#: [s] the longest the bridge waits after its last tick for its last samples to be acknowledged.
FLUSH_TIMEOUT_S = 5.0
#: [s] tick 0 still waiting after this long: the bridge logs for what (once), e.g. an external vertex.
WAIT_SAY_S = 2.0
#: A lockstep run's first resends the bridge logs (tick, who had not answered); later ones are counted.
RESENDS_LOGGED = 5
#: The bridge's parameters that can be set while the run goes on (the keys of a schedule's ``set``).
LIVE_SET_KEYS = ('ko', 'tau_max', 'digital_stiffness', 'strain')


class BridgeNode(Node):
    def __init__(self) -> None:
        super().__init__('bridge', namespace='/chain')
        # Imported here: the scenario core lives in oddchain_nodes (pure, no ROS).
        from oddchain_nodes.core.local_run import TickLoop
        from oddchain_nodes.core.scenario import load

        scenario = self.declare_parameter('scenario', 'truss').value
        ov_file = self.declare_parameter('overrides_file', '').value
        overrides = json.loads(Path(ov_file).read_text()) if ov_file else {}
        self.clock_mode = self.declare_parameter('clock', 'lockstep').value
        self.result_path = self.declare_parameter('result_path', '').value
        self.interrupted = False           # the tick loop was stopped by a signal (run())
        self.start_timeout = declare_number(self, 'start_timeout', 60.0)
        # With a recorder, tick 0 waits until it too has subscribed to every topic (nothing unrecorded).
        self.wait_for_recorder = bool(self.declare_parameter('wait_for_recorder', False).value)
        # With the camera, tick 0 also waits for the camera and the tracker (a cold start of OpenCV
        # and SciPy can take seconds: the run's first seconds would go unfilmed).
        self.wait_for_camera = bool(self.declare_parameter('wait_for_camera', False).value)
        # Tick 0 waits for this many extra /chain/state subscribers (a test's listener, a plotter).
        self.state_listeners = int(self.declare_parameter('state_listeners', 0).value)
        self.spin_mode = self.declare_parameter('spin', 'waitset').value
        if self.spin_mode not in ('waitset', 'executor'):
            raise ValueError(f"spin = {self.spin_mode!r} is not allowed: 'waitset' or 'executor'")
        if self.clock_mode not in ('lockstep', 'realtime'):
            raise ValueError(f"clock = {self.clock_mode!r} is not allowed: 'lockstep' or 'realtime'")
        self.scn = load(scenario, overrides)
        self.loop = TickLoop(self.scn)
        progress = self.declare_parameter('progress_file', '').value     # sim_bridge/progress.py
        self._progress = ProgressFile(progress, self.loop.n_ticks) if progress else None
        self._publish_run_info(self.declare_parameter('run_info_file', '').value, overrides)
        p = self.scn.chain
        self.n = p.n_vertices
        self.hinged = [i for i in range(self.n) if self.loop.engine.has_hinge[i]]
        self.enabled = [i for i in range(self.n) if self.loop.enabled[i]]
        qos = control_qos(self.clock_mode)
        self._enc_pub = {i: self.create_publisher(EncoderReading, encoder_topic(i), qos) for i in self.hinged}
        self._torque_sub = {i: self.create_subscription(TorqueCommand, torque_topic(i),
                                                        lambda m, i=i: self._on_torque(i, m), qos)
                            for i in range(self.n)}
        self._state_pub = self.create_publisher(ChainState, STATE_TOPIC, state_qos())
        self._clock_pub = self.create_publisher(Clock, '/clock', state_qos())
        self._recorder_ready = not self.wait_for_recorder
        self.waiting_for: list[str] = []         # what tick 0 still waits for (wait_for_graph)
        self._hot = list(self._torque_sub.values())
        if self.wait_for_recorder:
            from std_msgs.msg import Empty
            self._ready_sub = self.create_subscription(Empty, RECORDER_READY_TOPIC, self._on_recorder_ready,
                                                       latched_qos())
        # Lockstep: the run keeps behind its recorders, its own and any that join (recorder_pace).
        self._pace = None
        if self.clock_mode == 'lockstep':
            self._pace = RecorderPace(RECORDER_LAG_TICKS, RECORDER_WAIT_S,
                                      expected=[RUN_RECORDER_NODE] if self.wait_for_recorder else [])
            self._recorder_at: dict[str, tuple[str, int]] = {}      # name -> (host, pid)
            self._progress_sub = self.create_subscription(
                RecorderProgress, RECORDER_PROGRESS_TOPIC, self._on_recorder_progress, progress_qos())
            self._leaving_sub = self.create_subscription(
                RecorderProgress, RECORDER_LEAVING_TOPIC, self._on_recorder_leaving, leaving_qos())
            self._hot += [self._progress_sub, self._leaving_sub]
        self.create_service(Kick, KICK_SERVICE, self._on_kick)
        # Changes made from outside while the run goes on (kicks; ko, tau_max, digital_stiffness, strain
        # set on this node's parameters): applied as a scheduled event would be, published on
        # /chain/events (recorded) and kept for the run's analysis (``live_events``).
        self._events_pub = self.create_publisher(RunEvent, EVENTS_TOPIC, events_qos())
        self.live_events: list = []
        self._live_sets: dict[str, float] = {}
        self._live_kicks: list[dict] = []
        self._syncing = False
        for k in LIVE_SET_KEYS:
            declare_number(self, k, float(getattr(p, k)))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Scheduled changes of the controller (ko, tau_max, digital_stiffness) go to every vertex
        # through its parameter service, before the tick they belong to starts.
        self._param_clients = {i: self.create_client(SetParameters, f'{NAMESPACE}/{vertex_name(i)}/set_parameters')
                               for i in self.enabled}
        self.torque = np.zeros(self.n)
        self.last_cmd = {i: None for i in self.enabled}      # wall time of the last valid command
        self._tick_torques: dict[int, float] = {}
        self._answered_last: set[int] = set()          # vertices whose torque of the last tick came in
        self._torque_msgs = 0
        self.current_tick = 0
        self.absent: set[int] = set()
        self.counts = {'clamped': 0, 'non_finite': 0, 'unknown_vertex': 0, 'stale': 0, 'repeated': 0,
                       'tick_timeouts': 0, 'tick_resends': 0, 'watchdog_events': 0, 'kicks': 0, 'overruns': 0,
                       'parameter_pushes': 0, 'parameter_push_failures': 0}
        self._logged: set[str] = set()
        self.latencies: list[float] = []
        self.latency_ticks: list[int] = []           # the tick during which each torque arrived
        self._watchdog_zeroed: set[int] = set()

    def _publish_run_info(self, path: str, overrides: dict) -> None:
        from std_msgs.msg import String
        if path:
            text = Path(path).read_text()
        else:                                   # started by hand: describe the scenario ourselves
            from oddchain_nodes.dds_run import run_metadata
            text = json.dumps(run_metadata(self.scn, overrides, self.clock_mode), default=str)
        self._run_info_pub = self.create_publisher(String, RUN_INFO_TOPIC, latched_qos())
        self._run_info_pub.publish(String(data=text))

    # ------------------------------------------------------------ incoming
    def _once(self, kind: str, text: str) -> None:
        if kind not in self._logged:
            self._logged.add(kind)
            self.get_logger().warning(text + ' (logged once; counted)')

    def _on_torque(self, topic_vertex: int, msg: TorqueCommand) -> None:
        self._torque_msgs += 1                  # every message read (the realtime drain stops on none)
        v = int(msg.vertex)
        if v != topic_vertex or v not in self.last_cmd:
            self.counts['unknown_vertex'] += 1
            self._once('unknown', f'dropped a torque from unknown vertex {v} on {torque_topic(topic_vertex)}')
            return
        tau = float(msg.torque)
        if not math.isfinite(tau):
            self.counts['non_finite'] += 1
            self._once('nan', f'dropped a non-finite torque from vertex {v}')
            return
        bound = self.loop.tau_max            # the live saturation: a scheduled set changes it
        if abs(tau) > bound:
            self.counts['clamped'] += 1
            self._once('clamp', f'clamped torque {tau:.4g} N m from vertex {v} to +-{bound} N m')
            tau = math.copysign(bound, tau)
        now = time.time()
        self.last_cmd[v] = now
        if v in self.absent:
            self.absent.discard(v)
            self.get_logger().info(f'vertex {v} answers again at tick {self.current_tick}: rejoined')
        if self.clock_mode == 'lockstep':
            if int(msg.tick) == self.current_tick:
                self._tick_torques[v] = tau
            elif int(msg.tick) == self.current_tick - 1 and v in self._answered_last:
                self.counts['repeated'] += 1            # a resent torque whose first copy was in time
            else:
                self.counts['stale'] += 1               # an answer after its tick was given up on
        else:
            self.latencies.append(now - seconds(msg.stamp))
            self.latency_ticks.append(self.loop.engine.tick)
            self.torque[v] = tau
            self._watchdog_zeroed.discard(v)

    def _on_kick(self, req: Kick.Request, resp: Kick.Response) -> Kick.Response:
        mode = {Kick.Request.IMPULSE: 'impulse', Kick.Request.DISPLACEMENT: 'displacement'}.get(req.mode)
        try:
            if mode is None:
                raise ValueError(f'mode = {req.mode} is not allowed: IMPULSE (0) or DISPLACEMENT (1)')
            self.loop.engine.check_kick(int(req.vertex), mode, float(req.dx), float(req.dy))
            self._live_kicks.append({'vertex': int(req.vertex), 'mode': mode, 'dx': float(req.dx), 'dy': float(req.dy)})
            resp.accepted = True
        except ValueError as exc:
            resp.accepted, resp.message = False, str(exc)
        return resp

    def _on_set_parameters(self, params) -> SetParametersResult:
        """A live ``set`` from outside: checked as a schedule's ``set`` event is, applied at the start of
        the next tick (:meth:`_apply_live`). The start-up parameters cannot change."""
        if self._syncing:                  # the bridge itself, following a scheduled set
            return SetParametersResult(successful=True)
        args = {}
        for prm in params:
            if prm.name in LIVE_SET_KEYS:
                v = number_or_none(prm.value)
                if v is None:
                    return SetParametersResult(successful=False,
                                               reason=f'{prm.name} = {prm.value!r} is not allowed: must be a number')
                args[prm.name] = v
            else:
                return SetParametersResult(successful=False, reason=f'{prm.name} cannot change at run time '
                                           f'(live: {", ".join(LIVE_SET_KEYS)})')
        from oddchain_nodes.core.scenario import parse_event
        try:
            parse_event({'t': 0.0, 'set': args}, self.scn.chain, self.scn.duration, 'live')
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._live_sets.update(args)
        return SetParametersResult(successful=True)

    def _apply_live(self, executor) -> None:
        """The kicks and sets that came in since the last tick, applied as scheduled ones would be at the
        start of this tick (after the schedule's own): kicks first, as the schedule orders its events."""
        kicks, self._live_kicks = self._live_kicks, []
        for args in kicks:
            self.loop.engine.kick(**args)
            self.counts['kicks'] += 1
            self._live_event('kick', args)
        if self._live_sets:
            args, self._live_sets = self._live_sets, {}
            self.loop.apply_set(args)
            self.push_parameters(executor, args)
            self._live_event('set', args)

    def _scheduled_set(self, executor, args: dict) -> None:
        """A scheduled set: to the vertices, and into this node's parameters (what they read live)."""
        self.push_parameters(executor, args)
        self._syncing = True
        try:
            self.set_parameters([RclpyParameter(k, value=float(v)) for k, v in args.items() if k in LIVE_SET_KEYS])
        finally:
            self._syncing = False

    def _live_event(self, kind: str, args: dict) -> None:
        from oddchain_nodes.core.scenario import ScheduleEvent
        eng = self.loop.engine
        t = eng.tick * self.scn.chain.control_period
        self.live_events.append(ScheduleEvent(t, kind, dict(args)))
        self._events_pub.publish(RunEvent(t=t, tick=eng.tick, kind=kind, args_json=json.dumps(args)))
        self.get_logger().info(f'live {kind} at t = {t:.2f} s (tick {eng.tick}): {json.dumps(args)}')

    def push_parameters(self, executor, args: dict) -> None:
        """Set the scheduled controller parameters on every live vertex; wait (1 s at most) for the answers."""
        values = [Parameter(name=k, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v)))
                  for k, v in args.items() if k in ('ko', 'tau_max', 'digital_stiffness')]
        if not values:
            return
        futures = {}
        for i, cli in self._param_clients.items():
            if i in self.absent or not cli.service_is_ready():
                self.counts['parameter_push_failures'] += 1
                continue
            futures[i] = cli.call_async(SetParameters.Request(parameters=values))
        deadline = time.monotonic() + 1.0
        while any(not f.done() for f in futures.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for i, f in futures.items():
            ok = f.done() and f.result() is not None and all(r.successful for r in f.result().results)
            self.counts['parameter_pushes' if ok else 'parameter_push_failures'] += 1
            if not ok:
                self._once('push', f'vertex {i} did not accept {", ".join(p.name for p in values)}')

    # ------------------------------------------------------------ outgoing
    def _publish_encoders(self, tick: int, stamp: Time, counts=None):
        """Publish every hinged vertex's reading (``counts``: those of a resent tick); returns the counts."""
        counts = self.loop.encoder_counts() if counts is None else counts
        for i in self.hinged:
            m = EncoderReading()
            m.stamp = stamp
            m.tick = tick
            m.vertex = i
            m.raw_counts = counts[i]
            m.angle = counts_to_angle(counts[i], self.loop.cpr)
            self._enc_pub[i].publish(m)
        return counts

    def _publish_state(self, stamp: Time) -> None:
        eng = self.loop.engine
        pos = eng.positions()
        vel = eng.velocities()
        m = ChainState()
        m.stamp = stamp
        m.sim_time = eng.t
        m.tick = eng.tick
        m.x, m.y = pos[:, 0].tolist(), pos[:, 1].tolist()
        m.vx, m.vy = vel[:, 0].tolist(), vel[:, 1].tolist()
        m.angles = eng.angles().tolist()
        m.torques = self.loop.rec.torques[-1].tolist() if self.loop.rec.torques else [0.0] * self.n
        self._state_pub.publish(m)
        self._clock_pub.publish(Clock(clock=time_msg(eng.t)))
        if self._progress is not None:
            self._progress.update(eng.tick)

    # ------------------------------------------------------------ run
    def _on_recorder_ready(self, _msg) -> None:
        self._recorder_ready = True

    def wait_for_graph(self, executor) -> bool:
        """Wait until every vertex's topics are matched, so no tick-0 message is lost.

        The bridge's own links (its encoder, state and clock writers, its torque readers) are checked
        by their matched counts: the graph can list an endpoint before the writer and the reader have
        matched, and a reading sent then is lost (a 23-process start on 2 cores lost tick 0 that way).
        The recorder's readers are covered by its ready message (their own matched counts); the
        vertices' writers by their join (``VertexNode.join``). Links between other processes that
        neither covers (angles to a disabled vertex's neighbours, the camera) are seen on the graph."""
        start = time.monotonic()
        deadline = start + self.start_timeout
        said = False
        while time.monotonic() < deadline:
            self.waiting_for = self._unmatched()
            if self.waiting_for and not said and time.monotonic() - start > WAIT_SAY_S:   # once, in the log
                said = True
                self.get_logger().info(f'tick 0 waits for {", ".join(self.waiting_for[:8])}'
                                       f'{" ..." if len(self.waiting_for) > 8 else ""}')
            if not self.waiting_for:
                t_end = time.monotonic() + 0.3        # let the matched endpoints finish their handshake
                while time.monotonic() < t_end:
                    executor.spin_once(timeout_sec=0.05)
                return True
            executor.spin_once(timeout_sec=0.05)
        return False

    def _unmatched(self) -> list[str]:
        """What tick 0 still waits for (empty: nothing)."""
        hinged = set(self.hinged)
        extra = 1 if self.wait_for_recorder else 0
        out = [f'{encoder_topic(i)} readers' for i in self.hinged if self._enc_pub[i].get_subscription_count() < 1 + extra]
        out += [f'{torque_topic(i)} writer' for i in self.enabled if self._torque_sub[i].get_publisher_count() < 1]
        # the camera renders the states: its reader too (else its first frames are of no state)
        if self._state_pub.get_subscription_count() < extra + self.state_listeners + int(self.wait_for_camera):
            out.append(f'{STATE_TOPIC} readers')
        if self._clock_pub.get_subscription_count() < extra:
            out.append('/clock recorder')
        if not self._recorder_ready:            # every topic the recorder was given has matched
            out.append(f'the recorder ({RECORDER_READY_TOPIC})')
        if self.wait_for_camera:
            for topic, pubs, subs in (('/camera/image_raw', 1, 1), ('/chain/markers', 1, extra)):
                # the tracker creates /chain/markers once its image reader has matched the camera's
                # writer (tracker_node), so the publisher on the graph means the image link is up
                if self.count_publishers(topic) < pubs or self.count_subscribers(topic) < subs:
                    out.append(topic)
        for i in self.hinged:
            need = sum(1 for j in (i - 1, i + 1) if j in hinged)
            if self.count_publishers(angle_topic(i)) < 1 or self.count_subscribers(angle_topic(i)) < need:
                out.append(f'{angle_topic(i)}')
        return out

    def run(self, executor) -> dict:
        if not self.wait_for_graph(executor):
            raise RuntimeError(f'tick 0 not started: after {self.start_timeout} s still waiting for '
                               f'{", ".join(self.waiting_for[:6])}{" ..." if len(self.waiting_for) > 6 else ""}')
        if self.spin_mode == 'waitset':
            from oddchain_nodes.take_loop import TakeLoop
            take = TakeLoop(self, executor, self._hot)
            self._spin = take.spin_once
        else:
            take = None
            self._spin = lambda timeout: executor.spin_once(timeout_sec=timeout)
        t0, c0 = time.perf_counter(), time.process_time()
        self._t_loop = t0
        error = None
        self.get_logger().info(f'tick loop started ({self.clock_mode}, {self.loop.n_ticks} ticks)')
        try:
            if self.clock_mode == 'lockstep':
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
        except SimulationDiverged as exc:
            error = str(exc)
            self.get_logger().error(error)
        except (KeyboardInterrupt, Exception) as exc:
            # Stopped by the launcher or the user: keep what was recorded until now. A signal shuts
            # the context down from its handler, so the tick loop's next publish, take or wait can
            # raise instead (RCLError "context is invalid": it lost the result of one Ctrl-C test in
            # three after a SIGKILL test, 2026-12-14); any error raised once the context is down is
            # the stop, not a failure, and is named in the log (a Ctrl-C test in CI found no result
            # file, 2026-12-17, its logs gone).
            signalled = isinstance(exc, (KeyboardInterrupt, ExternalShutdownException))
            if not signalled and self.context.ok():
                raise
            if not signalled:
                self.get_logger().info(f'stopped by a signal during the tick loop ({type(exc).__name__}: '
                                       f'{str(exc).splitlines()[0] if str(exc) else ""})')
            error = f'interrupted after {self.loop.engine.tick} of {self.loop.n_ticks} ticks'
            self.interrupted = True
        finally:
            if take is not None:
                try:
                    take.close()
                except Exception:          # handles of a context a signal shut down: the summary matters more
                    if self.context.ok():
                        raise
            if self._progress is not None:          # its last tick is written: the launcher reads the file
                self._progress.close()
                self._progress = None
            self.loop.rec.drop_partial_tick()        # a signal may have stopped a tick's bookkeeping midway
            n_lat = min(len(self.latencies), len(self.latency_ticks))
            del self.latencies[n_lat:], self.latency_ticks[n_lat:]
        wall = time.perf_counter() - t0
        self.get_logger().info(f'tick loop ended after {self.loop.engine.tick} ticks')
        out = self._summary(wall, error)
        out['bridge_cpu_s'] = time.process_time() - c0      # this process, during the tick loop
        fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
        out['rt_priority'] = os.sched_getparam(0).sched_priority if fifo else 0     # in effect in the bridge
        return out

    def _run_lockstep(self, executor) -> None:
        p = self.scn.chain
        timeout = float(self.scn.run['tick_timeout'])
        resend = float(self.scn.run['tick_resend'])
        spin, warn = (lambda: self._spin(0.02)), self.get_logger().warning
        for n in range(self.loop.n_ticks):
            self._pace.keep_behind(n, spin, warn, self._recorder_alive)
            self.loop.apply_schedule(on_set=lambda a: self._scheduled_set(executor, a))
            self._apply_live(executor)
            self.current_tick = n
            self._answered_last = set(self._tick_torques)
            self._tick_torques = {}
            stamp = time_msg(n * p.control_period)
            counts = self._publish_encoders(n, stamp)       # a kick served meanwhile must not change a resend
            waiting = set(self.enabled) - self.absent
            t_sent = time.monotonic()
            deadline, next_resend = t_sent + timeout, t_sent + resend
            while not waiting.issubset(self._tick_torques):
                now = time.monotonic()
                if now >= next_resend and now < deadline:
                    # A sample lost on the way (a reading, an angle or a torque) stalls the tick until
                    # the writer's next heartbeat (Fast DDS: 3 s). Every vertex gets the same readings
                    # again: those that answered send their torque again, the others their angle.
                    self._publish_encoders(n, stamp, counts)
                    self.counts['tick_resends'] += 1
                    next_resend = now + resend
                    self._say_resend(n, sorted(waiting - set(self._tick_torques)), now - t_sent)
                remaining = deadline - now
                if remaining <= 0:
                    late = sorted(waiting - set(self._tick_torques))
                    self.counts['tick_timeouts'] += 1
                    for v in late:
                        self.absent.add(v)
                        self.counts['watchdog_events'] += 1
                        self.get_logger().warning(f'tick {n}: no torque from vertex {v} within {timeout} s; '
                                                  'its motor torque is zeroed until it answers')
                    break
                self._spin(min(remaining, max(next_resend - now, 0.0), 0.5))
                waiting = set(self.enabled) - self.absent
            torques = np.zeros(self.n)
            for v, tau in self._tick_torques.items():
                torques[v] = tau
            self.loop.advance(torques)
            self._publish_state(time_msg(self.loop.engine.t))
            if n == 0:
                self._first_tick_done()

    def _say_resend(self, tick: int, late: list[int], after: float) -> None:
        """The first RESENDS_LOGGED resends of a run in the log (which tick, who had not answered), so
        that a rare one can be traced; the rest are counted only (``tick_resends``)."""
        k = self.counts['tick_resends']
        if k <= RESENDS_LOGGED:
            self.get_logger().info(f'tick {tick}: readings sent again, {after:.3f} s without the torque of '
                                   f'vertex {", ".join(map(str, late))}'
                                   + ('; further resends are counted only' if k == RESENDS_LOGGED else ''))

    def _on_recorder_progress(self, m) -> None:
        self._recorder_at[m.recorder] = (m.host, m.pid)
        self._pace.heard(m.recorder, m.tick)

    def _on_recorder_leaving(self, m) -> None:
        self._pace.leaves(m.recorder)

    def _recorder_alive(self, name: str) -> bool:
        """False only for a recorder on this host whose process is gone (one on another host, or one
        not heard from yet, counts as alive: the pace gives up on it after RECORDER_WAIT_S)."""
        host, pid = self._recorder_at.get(name, ('', 0))
        return not (host == socket.gethostname() and pid > 0) or process_alive(pid)

    def _run_realtime(self, executor) -> None:
        p = self.scn.chain
        period = p.control_period
        wd = float(self.scn.run['watchdog_timeout'])
        start = time.monotonic()
        for n in range(self.loop.n_ticks):
            self.loop.apply_schedule(on_set=lambda a: self._scheduled_set(executor, a))
            self._apply_live(executor)
            self._publish_encoders(n, time_msg(time.time()))
            deadline = start + (n + 1) * period
            # Always drain what has arrived, even when the tick is late (else a late bridge would
            # never read a torque), but stop at the first spin that reads no torque: each spin
            # builds a wait set, and on time there is usually nothing waiting. A tick that
            # overran its period is counted and the clock re-based.
            for _ in range(2 * self.n + 4):
                before = self._torque_msgs
                self._spin(0.0)
                if self._torque_msgs == before:
                    break
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._spin(remaining)
            if time.monotonic() - deadline > period:
                self.counts['overruns'] += 1
                start = time.monotonic() - (n + 1) * period
            now = time.time()
            for v, last in self.last_cmd.items():
                if (last is None or now - last > wd) and v not in self._watchdog_zeroed and n > 0:
                    self._watchdog_zeroed.add(v)
                    self.counts['watchdog_events'] += 1
                    self.torque[v] = 0.0
                    self.get_logger().warning(f'watchdog: vertex {v} silent for > {wd * 1e3:.0f} ms; torque zeroed')
            self.loop.advance(self.torque.copy())
            self._publish_state(time_msg(now))
            if n == 0:
                self._first_tick_done()

    def _first_tick_done(self) -> None:
        """Log the end of tick 0, and how long it took (a slow start shows here, not as a slow run)."""
        self.get_logger().info(f'first tick done, {time.perf_counter() - self._t_loop:.3f} s after the tick loop '
                               'started')

    def _summary(self, wall: float, error) -> dict:
        from oddchain_nodes.core.local_run import observables
        from oddchain_nodes.core.scenario import with_events
        eng = self.loop.engine
        out = {'scenario': self.scn.name, 'transport': 'dds', 'clock': self.clock_mode, 'sim_time_s': eng.t,
               'wall_time_s': wall, 'ticks': eng.tick, 'n_vertices': self.n,
               'tick_timeouts': self.counts['tick_timeouts'], 'tick_resends': self.counts['tick_resends'],
               'watchdog_events': self.counts['watchdog_events'],
               'absent_vertices': sorted(self.absent),
               'dropped': {k: self.counts[k] for k in ('clamped', 'non_finite', 'unknown_vertex', 'stale', 'repeated')},
               'kicks': self.counts['kicks'] + self.loop.kicks_applied, 'integrator_steps': eng.stats.steps,
               'parameter_pushes': self.counts['parameter_pushes'],
               'parameter_push_failures': self.counts['parameter_push_failures']}
        if self.clock_mode == 'realtime' and self.latencies:
            lat = np.array(self.latencies) * 1e3
            out['latency_ms'] = {'median': float(np.median(lat)), 'p99': float(np.percentile(lat, 99)),
                                 'max': float(lat.max()), 'count': int(len(lat)),
                                 'max_at_s': float(self.latency_ticks[int(lat.argmax())] * self.scn.chain.control_period)}
            expected = eng.tick * len(self.enabled)
            out['torques_delivered_fraction'] = len(lat) / expected if expected else 0.0
        if self.clock_mode == 'realtime':
            out['overruns'] = self.counts['overruns']
        elif self._pace.recorders:
            out['recorder_waits'] = self._pace.summary()
        if self.live_events:             # the analysis knows of the kicks and sets made from outside
            self.loop.scn = with_events(self.scn, self.live_events)
            out['live_events'] = [{'t': e.t, e.kind: e.args} for e in self.live_events]
        out.update(observables(self.loop))
        if error:
            out['error'] = error
        return out

    def flush_published(self, timeout: float = FLUSH_TIMEOUT_S) -> list[str]:
        """Wait until every matched reader has acknowledged the last samples of the state, the clock and,
        when a recorder records the run (its own, or one that joined a lockstep run), the readings of
        the vertices still there; returns the topics
        that were not (best-effort writers, realtime readings, count as acknowledged). Without a recorder
        the readings are left out: the vertices have answered them, and the reader of a killed vertex
        stays matched until Fast DDS notices it is gone, which made a respawn run wait the whole timeout."""
        from oddchain_nodes.node_main import wait_for_acks
        pubs = [self._state_pub, self._clock_pub, self._events_pub]
        if self.wait_for_recorder or (self._pace is not None and self._pace.recorders):
            pubs += [p for i, p in self._enc_pub.items() if i not in self.absent]
        unacked = wait_for_acks(pubs, timeout, stop=lambda: not self.context.ok())     # a signal: stop waiting
        if unacked:
            why = 'stopped by a signal' if not self.context.ok() else f'after {timeout:g} s'
            self.get_logger().warning(f'{why}, the last samples on {", ".join(unacked)} are not '
                                      'acknowledged by every subscriber')
        return unacked

    def write_result(self, summary: dict, trajectory: bool = True) -> None:
        """The run's summary (``result_path``, replaced atomically) and, with ``trajectory``, its ticks
        (``result_path.npz``: t, positions, dtheta, torques)."""
        if not self.result_path:
            return
        path = Path(self.result_path)
        if trajectory:
            rec = self.loop.rec
            np.savez(str(path) + '.npz', t=np.array(rec.t), positions=np.array(rec.positions),
                     dtheta=np.array(rec.dtheta), torques=np.array(rec.torques))
        tmp = path.with_suffix('.tmp')
        tmp.write_text(json.dumps(summary, indent=1))
        tmp.replace(path)


def end_run(node: 'BridgeNode', summary: dict) -> None:
    """After the tick loop: write the result at once, then, for a run that ended by itself, wait for
    the last samples to be acknowledged (:meth:`BridgeNode.flush_published`) and write the summary again
    with the topics that were not.

    The result comes first so that nothing stops the bridge between its last tick and the file. A run
    stopped by a signal does not wait for acknowledgements: it is stopping, and the launcher kills
    what has not ended soon after its SIGINT (``launcher.STOP_GRACE_S``; after a node died 1 s,
    ``FAILED_STOP_GRACE_S``). Whether a signal stopped it is the tick loop's to say
    (``node.interrupted``), not the context's: rclpy shuts the context down from a thread of its own,
    which can come after the main thread's KeyboardInterrupt. A Ctrl-C test's bridge found the
    context still up, waited for the acknowledgements of readers that were stopping too, and was
    killed before it wrote anything (2026-12-24: its log ended at "tick loop ended")."""
    node.write_result(summary)
    if node.interrupted:
        return
    try:
        if not node.context.ok():        # a signal after the last tick: the run is stopping
            return
        unacked = node.flush_published()
    except RCLError as exc:              # the context went down during the wait (a signal)
        unacked = [f'not checked: {exc}'.splitlines()[0]]
    if unacked:
        summary['unacknowledged_topics'] = unacked
        node.write_result(summary, trajectory=False)


def _run_and_write(node: 'BridgeNode') -> None:
    from oddchain_nodes.take_loop import kept_executor
    executor = kept_executor(node)          # its signal guard condition: oddchain_nodes.take_loop's note
    end_run(node, node.run(executor))


def main(args=None) -> None:
    from oddchain_nodes.node_main import run_node
    run_node(BridgeNode, body=_run_and_write, args=args)


if __name__ == '__main__':
    main()
