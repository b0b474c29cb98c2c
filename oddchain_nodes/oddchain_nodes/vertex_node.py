"""One motorised vertex of the chain, as its ESP32 runs it: one process, one node.

Data flow per control tick (DESIGN.md):
  /chain/vNN/encoder (from the bridge) -> publish /chain/vNN/angle (to both neighbours)
  neighbours' /chain/v(NN+-1)/angle    -> torque law (sim_bridge.torque_law.odd_torque, or the
                                           scenario's controller: sim_bridge.controller)
                                        -> /chain/vNN/torque (to the bridge's motor model)

The vertex is driven by the arrival of its encoder reading (the ESP32 sampling loop), not by an
rclpy timer: timers are costly in rclpy (rclpy issue 1389) and would add up to one period of delay.
* lockstep: the torque for tick n is computed once the vertex has its own reading for tick n and
  both neighbours' angles for tick n. A neighbour silent for longer than ``neighbor_timeout``
  (checked when the next reading arrives, or by a slow 10 Hz watchdog timer) counts as missing,
  dtheta = 0, the paper's rule for a missing neighbour (logged once, and again when it answers).
  It is not waited for again until it answers, as the bridge does with a silent vertex: a dead
  neighbour costs one timeout, not one per tick. A lockstep run then no longer equals the local run. A reading of a tick already handled (the
  bridge's ``tick_resend``) sends the angle again and the same torque again; an older one, nothing.
* realtime: the torque is computed at once from the newest neighbour angles received.

Parameters settable at run time (a sweep changes ``ko`` live): ko, tau_max, digital_stiffness,
enabled, control_rate, theta0, neighbor_timeout. Fixed at start: index, n_vertices, clock,
``has_hinge`` (false for the end vertex of a free end, the walker's foot: it has no hinge angle, gets
no reading and never commands, so it has no angle or torque writer, whose empty topics would stand
in a recording and in ``topic list``), ``join_timeout`` (how long :meth:`VertexNode.join` waits for the vertex's links,
10 s; a run with an external vertex gives its vertices as long as the bridge waits for it) and
``exit_with_bridge`` (a vertex started on its own, ``oddchain vertex``: exit once the bridge's
encoder writer has been gone for ``node_main.BRIDGE_GONE_S``, i.e. the run has ended; launched vertices are
stopped by the launcher).
``controller_file`` (fixed at start; '' = the odd torque): a JSON file holding the scenario's
``controller`` and ``controller_args``; the law is built once, at start, and called once per tick.
``spin`` (fixed at start): ``waitset`` (default) takes the three subscriptions from the vertex's own
wait set (:mod:`oddchain_nodes.take_loop`; the parameter services are served through the executor
when they are called); ``executor`` spins a SingleThreadedExecutor, the naive design the benchmark
compares against.
"""
from __future__ import annotations

import json
import math
import time

from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

from oddchain_msgs.msg import EncoderReading, TorqueCommand, VertexAngle
from oddchain_nodes.node_main import Departure, run_node
from oddchain_nodes.take_loop import TakeLoop, kept_executor
from sim_bridge.controller import VertexInfo, default_law, vertex_law
from sim_bridge.ros_params import declare_number, number_or_none
from sim_bridge.topics import angle_topic, control_qos, encoder_topic, torque_topic


class VertexNode(Node):
    def __init__(self, **node_kwargs) -> None:       # node_kwargs: rclpy Node options (context, overrides)
        super().__init__('vertex', **node_kwargs)
        self.index = self.declare_parameter('index', 0).value
        self.n_vertices = self.declare_parameter('n_vertices', 2).value
        self.ko = declare_number(self, 'ko', 0.0)
        self.tau_max = declare_number(self, 'tau_max', 0.012)
        self.digital_stiffness = declare_number(self, 'digital_stiffness', 0.0)
        self.enabled = self.declare_parameter('enabled', True).value
        self.has_hinge = self.declare_parameter('has_hinge', True).value
        self.control_rate = declare_number(self, 'control_rate', 100.0)
        self.theta0 = declare_number(self, 'theta0', math.pi)
        self.clock_mode = self.declare_parameter('clock', 'lockstep').value
        self.neighbor_timeout = declare_number(self, 'neighbor_timeout', 0.5)
        self.spin_mode = self.declare_parameter('spin', 'waitset').value
        # Recorders of the run: readers of this vertex's angle and torque besides the control loop's.
        self.recorders = int(self.declare_parameter('recorders', 0).value)
        self.join_timeout = declare_number(self, 'join_timeout', 10.0)
        self.exit_with_bridge = bool(self.declare_parameter('exit_with_bridge', False).value)
        self._bridge = Departure()     # the bridge's encoder writer
        self._bridge_checked = 0.0
        # Neighbours that share an angle (those with a hinge); [-1] = both adjacent indices.
        neighbors = list(self.declare_parameter('neighbors', [-1]).value)
        self._validate()
        self._law = self._build_law(str(self.declare_parameter('controller_file', '').value))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        qos = control_qos(self.clock_mode)
        # A vertex without a hinge has no angle to share (and no torque: join()).
        self._angle_pub = self.create_publisher(VertexAngle, angle_topic(self.index), qos) if self.has_hinge else None
        self._qos = qos
        self._torque_pub = None       # created by join(), once the vertex's links are matched
        self._enc_sub = self.create_subscription(EncoderReading, encoder_topic(self.index), self._on_encoder, qos)
        if neighbors == [-1]:
            neighbors = [self.index - 1, self.index + 1]
        self._neighbors = [j for j in neighbors if 0 <= j < self.n_vertices and abs(j - self.index) == 1]
        # Latest angle per neighbour: tick -> deviation (lockstep keeps a few ticks), and arrival time.
        self._nb_angles: dict[int, dict[int, float]] = {j: {} for j in self._neighbors}
        self._nb_latest: dict[int, tuple[int, float, float]] = {}     # j -> (tick, deviation, wall time)
        self._nb_subs = [self.create_subscription(VertexAngle, angle_topic(j), self._on_angle, qos)
                         for j in self._neighbors]
        self.hot = [self._enc_sub] + self._nb_subs       # what the control loop waits on
        self._pending = None          # (tick, stamp, own deviation, wall time received) in lockstep
        self.commands = 0
        self._joined = False          # set by join(): a command computed before is held in _last
        self.held_commands = 0        # commands computed during join() (the newest is sent at its end)
        self._last = None             # the last TorqueCommand computed (sent again for a resent reading)
        self._done_tick = None        # the last lockstep tick handled (commanded, or not for a disabled motor)
        self.resent_commands = 0
        self._silent: set[int] = set()
        if self.clock_mode == 'lockstep' and self.spin_mode == 'executor':
            self.create_timer(0.1, self._on_watchdog)     # the wait-set loop checks it itself

    # ------------------------------------------------------------ parameters
    def _validate(self) -> None:
        if self.clock_mode not in ('lockstep', 'realtime'):
            raise ValueError(f"clock = {self.clock_mode!r} is not allowed: 'lockstep' or 'realtime'")
        if self.spin_mode not in ('waitset', 'executor'):
            raise ValueError(f"spin = {self.spin_mode!r} is not allowed: 'waitset' or 'executor'")
        if not (0 <= self.index < self.n_vertices):
            raise ValueError(f'index = {self.index} is not allowed: must be in [0, {self.n_vertices - 1}]')
        for name in ('ko', 'tau_max', 'digital_stiffness', 'control_rate', 'theta0'):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f'{name} = {v} is not allowed: must be finite')
        if self.tau_max <= 0 or self.control_rate <= 0:
            raise ValueError('tau_max and control_rate must be > 0')

    def _build_law(self, controller_file: str):
        """The vertex's control law: the odd torque, or the controller the file names (a ControllerError,
        a ValueError, says what is wrong with it: one line, exit 2)."""
        if not controller_file:
            return default_law
        with open(controller_file) as fh:
            cfg = json.load(fh)
        return vertex_law(cfg['controller'], cfg['controller_args'],
                          VertexInfo(int(self.index), int(self.n_vertices), 1.0 / self.control_rate))

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name in ('ko', 'tau_max', 'digital_stiffness', 'theta0', 'control_rate', 'neighbor_timeout'):
                v = number_or_none(p.value)
                if v is None:
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} = {p.value!r} is not allowed: must be a number')
                if not math.isfinite(v) or (p.name in ('tau_max', 'control_rate') and v <= 0):
                    return SetParametersResult(successful=False, reason=f'{p.name} = {v} is not allowed')
                setattr(self, p.name, v)
            elif p.name == 'enabled':
                setattr(self, p.name, bool(p.value))
            elif p.name in ('index', 'n_vertices', 'clock', 'spin', 'controller_file', 'has_hinge'):
                return SetParametersResult(successful=False, reason=f'{p.name} cannot change at run time')
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------ callbacks
    def _on_encoder(self, msg: EncoderReading) -> None:
        if not self.has_hinge:          # no bridge sends one a reading; one from elsewhere has nothing to go to
            return
        dev = msg.angle - self.theta0
        out = VertexAngle()
        out.stamp = msg.stamp
        out.tick = msg.tick
        out.vertex = self.index
        out.angle = msg.angle
        out.deviation = dev
        self._angle_pub.publish(out)
        if self.clock_mode == 'realtime':
            self._command(msg.tick, msg.stamp, dev, {j: v[1] for j, v in self._nb_latest.items()})
            return
        tick = int(msg.tick)
        if self._done_tick is not None and tick <= self._done_tick:
            # The bridge sent this tick's reading again (tick_resend): the angle went out once more
            # above, for a neighbour that lost it; the torque goes out again, the same one.
            if self._joined and self._last is not None and self._last.tick == tick:
                self._torque_pub.publish(self._last)
                self.resent_commands += 1
            return
        if self._pending is not None and self._pending[0] == tick:
            return                     # still waiting for a neighbour: keep the first receipt's time
        self._pending = (tick, msg.stamp, dev, time.monotonic())
        self._try_lockstep()

    def _on_angle(self, msg: VertexAngle) -> None:
        j = int(msg.vertex)
        if j not in self._nb_angles:
            return
        self._nb_latest[j] = (int(msg.tick), float(msg.deviation), time.monotonic())
        if j in self._silent:
            self._silent.discard(j)
            # Its angle can come late (a joining process's first samples, most likely repaired after
            # a heartbeat): say from which of our ticks on it counts again, not only the angle's tick.
            here = self._pending[0] if self._pending is not None else (
                None if self._done_tick is None else self._done_tick + 1)
            at = '' if here is None else f', used here from tick {here} on'
            self.get_logger().info(f'neighbour {j} answers again (its angle of tick {int(msg.tick)}{at})')
        if self.clock_mode == 'lockstep':
            book = self._nb_angles[j]
            book[int(msg.tick)] = float(msg.deviation)
            if len(book) > 64:
                for t in sorted(book)[:-32]:
                    del book[t]
            self._try_lockstep()

    def _on_watchdog(self) -> None:
        if self._pending is not None:
            self._try_lockstep()

    def _try_lockstep(self) -> None:
        if self._pending is None:
            return
        tick, stamp, dev, t_recv = self._pending
        now = time.monotonic()
        values = {}
        for j in self._neighbors:
            book = self._nb_angles[j]
            if tick in book:
                values[j] = book[tick]
                continue
            last = self._nb_latest.get(j)
            silent_since = last[2] if last is not None else t_recv
            if j not in self._silent and now - max(silent_since, t_recv) < self.neighbor_timeout:
                return                 # wait for this neighbour (once silent, not again until it answers)
            values[j] = 0.0            # missing neighbour: dtheta = 0 (paper's end rule)
            if j not in self._silent:
                self._silent.add(j)
                self.get_logger().warning(f'tick {tick}: no angle from neighbour {j} within '
                                          f'{self.neighbor_timeout:g} s; dtheta = 0 for it until it answers')
        self._pending = None
        self._done_tick = tick
        self._command(tick, stamp, dev, values)
        for j in self._neighbors:
            book = self._nb_angles[j]
            for t in [t for t in book if t <= tick]:
                del book[t]

    def join(self, executor, timeout: float = 10.0) -> bool:
        """Join the control loop only once this vertex's links are matched, in both directions.

        A reliable sample sent to a reader that has not yet matched its writer is dropped and only
        resent after the next heartbeat (seconds), which stalled tick 0 of a 23-process start. The
        bridge can check only its own side of each link; so the vertex waits until its readers
        (encoder, neighbours' angles) have matched their writers and its angle writer has matched
        every neighbour (and the run's ``recorders``), and only then creates its torque writer,
        which the bridge waits for before tick 0. It then waits for that writer to match the
        bridge's reader (and the recorders') from its own side too: a crawler run once lost vertex
        4's tick-0 torque, sent before its writer knew the bridge. The bridge, which sees the writer
        from its own side, may start tick 0 meanwhile, and the executor spun here (for the parameter
        services) also runs the encoder and angle callbacks: a torque computed before the join ends
        is held (the newest one) and sent when it ends, never published to a writer that does not
        yet know the bridge (a volatile writer never resends it: a 22-vertex wave run lost vertex
        16's tick-0 torque that way, a 2 s tick timeout). After ``timeout`` s (a neighbour is dead)
        it joins anyway and says so."""
        deadline = time.monotonic() + timeout
        ok = not self.has_hinge        # a vertex without a hinge gets no reading and never commands
        while not ok:
            ok = (self._enc_sub.get_publisher_count() >= 1
                  and all(s.get_publisher_count() >= 1 for s in self._nb_subs)
                  and self._angle_pub.get_subscription_count() >= len(self._neighbors) + self.recorders)
            if ok or time.monotonic() >= deadline:
                break
            executor.spin_once(timeout_sec=0.02)
        if self.has_hinge:
            self._torque_pub = self.create_publisher(TorqueCommand, torque_topic(self.index), self._qos)
        while ok and self.enabled and self.has_hinge and self._torque_pub.get_subscription_count() < 1 + self.recorders:
            if time.monotonic() >= deadline:
                ok = False
                break
            executor.spin_once(timeout_sec=0.02)
        if not ok:
            self.get_logger().warning(f'links not all matched after {timeout:g} s; joining anyway')
        self._joined = True
        if self.held_commands:
            self._torque_pub.publish(self._last)
            self.get_logger().info(f'tick {self._last.tick}: torque computed while joining, sent at the end '
                                   'of the join')
        return ok

    def _command(self, tick: int, stamp, dev: float, nb: dict[int, float]) -> None:
        if not self.enabled or not self.has_hinge:
            return
        prev = nb.get(self.index - 1, 0.0)
        nxt = nb.get(self.index + 1, 0.0)
        torque, saturated = self._law(tick, prev, dev, nxt, self.ko, self.tau_max, self.digital_stiffness)
        msg = TorqueCommand()
        msg.stamp = stamp
        msg.tick = tick
        msg.vertex = self.index
        msg.torque = torque
        msg.saturated = saturated
        self.commands += 1
        self._last = msg
        if not self._joined:
            self.held_commands += 1
            return
        self._torque_pub.publish(msg)


    def bridge_gone(self) -> bool:
        """With ``exit_with_bridge``: the bridge's encoder writer was matched and has been gone for
        ``node_main.BRIDGE_GONE_S`` (the run has ended). Checked at most twice a second."""
        now = time.monotonic()
        if not self.exit_with_bridge or now - self._bridge_checked < 0.5:
            return False
        self._bridge_checked = now
        if self._bridge.gone(self._enc_sub.get_publisher_count() >= 1):
            self.get_logger().info(f'the bridge has gone (the run has ended) after {self.commands} commands: exiting')
            return True
        return False


def spin_vertex(node: VertexNode) -> None:
    executor = kept_executor(node)          # its signal guard condition: take_loop's note
    node.join(executor, node.join_timeout)
    if node.spin_mode == 'executor':
        while node.context.ok() and not node.bridge_gone():      # executor.spin(), and the bridge check
            executor.spin_once(timeout_sec=0.1)
        return
    loop = TakeLoop(node, executor, node.hot)
    try:
        while not node.bridge_gone():
            loop.spin_once(0.1)
            node._on_watchdog()                  # lockstep: a neighbour silent for neighbor_timeout
    finally:
        loop.close()


def main(args=None) -> None:
    run_node(VertexNode, body=spin_vertex, args=args)


if __name__ == '__main__':
    main()
