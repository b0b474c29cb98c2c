"""A vertex of your own: the whole contract between one vertex and the emulated chain, in plain rclpy.

Run a scenario with a vertex left out of its launch, and this node in its place (another terminal, the
same ROS_DOMAIN_ID)::

    ./oddchain run truss --external-vertices 2
    tools/in-env python -m oddchain_nodes.examples.own_vertex 2 --ros-args -p ko:=0.006

It uses nothing of oddchain but its messages (``oddchain_msgs``), so it is also a template for a node
on the robot's own board, or a bridge to one. The contract (what ``oddchain_nodes/vertex_node.py``
does, with less care for faults):

* **Name** ``/chain/vNN``, with parameters ``ko``, ``tau_max``, ``digital_stiffness`` [SI]: the bridge
  pushes a scenario's scheduled ``set`` (and a live one) through the node's ``set_parameters`` service.
* **In:** ``/chain/vNN/encoder`` (``EncoderReading``: the bridge's tick, the hinge angle theta [rad],
  flat = pi) and each neighbour's ``/chain/vMM/angle`` (``VertexAngle``, its ``deviation`` theta - pi);
  a neighbour without a hinge (a free end) sends none and counts as 0 (``-p neighbors:=[3]``).
* **Out, per reading:** ``/chain/vNN/angle`` (``VertexAngle``, the reading's stamp and tick), then
  ``/chain/vNN/torque`` (``TorqueCommand``: that stamp and tick, the torque [N m] clipped to
  +-tau_max), once the neighbours' angles of the same tick are in (lockstep). A reading of a tick
  already answered (the bridge sends it again after ``tick_resend``) gets the same angle and
  torque again.
* **QoS** (``sim_bridge/topics.py``): lockstep reliable, keep last 50, volatile; realtime best effort,
  keep last 1 (and the torque from the newest neighbour angles at once).
* **Start-up order:** the bridge starts tick 0 once it sees every vertex's torque writer; so create
  the torque writer last, once the node's other links are matched (its readers have their writers,
  its angle writer has its neighbours' readers), or a first reading can be lost. And send on it only
  once it has matched the bridge's reader from its own side: the bridge may see the writer before
  the writer knows the reader, and a first torque sent then is lost (the tick is sent again after
  ``tick_resend``).
* **End:** the run is over when the bridge's encoder writer has gone.
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from oddchain_msgs.msg import EncoderReading, TorqueCommand, VertexAngle


class OwnVertex(Node):
    def __init__(self, index: int, n_vertices: int) -> None:
        super().__init__(f'v{index:02d}', namespace='/chain')
        self.index = index
        self.ko = self.declare_parameter('ko', 0.0).value
        self.tau_max = self.declare_parameter('tau_max', 0.012).value
        self.digital_stiffness = self.declare_parameter('digital_stiffness', 0.0).value
        self.realtime = self.declare_parameter('clock', 'lockstep').value == 'realtime'
        self.add_on_set_parameters_callback(self._on_set)
        if self.realtime:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
        else:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        self.qos = qos
        # the neighbours that have a hinge (a free end has none and sends no angle: leave it out)
        wanted = self.declare_parameter('neighbors', [index - 1, index + 1]).value
        self.neighbors = [j for j in wanted if 0 <= j < n_vertices and abs(j - index) == 1]
        self.nb: dict[int, dict[int, float]] = {j: {} for j in self.neighbors}     # tick -> deviation
        self.latest = {j: 0.0 for j in self.neighbors}
        self.pending = None            # (tick, stamp, own deviation) waiting for the neighbours
        self.answered: dict[int, TorqueCommand] = {}
        self.angle_pub = self.create_publisher(VertexAngle, f'/chain/v{index:02d}/angle', qos)
        self.enc_sub = self.create_subscription(EncoderReading, f'/chain/v{index:02d}/encoder', self._on_reading, qos)
        self.nb_subs = [self.create_subscription(VertexAngle, f'/chain/v{j:02d}/angle', self._on_angle, qos)
                        for j in self.neighbors]
        self.torque_pub = None

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for p in params:
            if p.name in ('ko', 'tau_max', 'digital_stiffness'):
                setattr(self, p.name, float(p.value))
        return SetParametersResult(successful=True)

    def links_matched(self) -> bool:
        return (self.enc_sub.get_publisher_count() >= 1 and all(s.get_publisher_count() >= 1 for s in self.nb_subs)
                and self.angle_pub.get_subscription_count() >= len(self.neighbors))

    def _on_reading(self, msg: EncoderReading) -> None:
        dev = msg.angle - math.pi
        self.angle_pub.publish(VertexAngle(stamp=msg.stamp, tick=msg.tick, vertex=self.index, angle=msg.angle,
                                           deviation=dev))
        if msg.tick in self.answered:                      # a reading sent again: the same answer again
            self.torque_pub.publish(self.answered[msg.tick])
            return
        self.pending = (msg.tick, msg.stamp, dev)
        self._try_command()

    def _on_angle(self, msg: VertexAngle) -> None:
        self.nb[msg.vertex][msg.tick] = msg.deviation
        self.latest[msg.vertex] = msg.deviation
        self._try_command()

    def _try_command(self) -> None:
        if self.pending is None or self.torque_pub is None:
            return
        tick, stamp, dev = self.pending
        if self.realtime:
            values = dict(self.latest)
        elif all(tick in self.nb[j] for j in self.neighbors):
            values = {j: self.nb[j].pop(tick) for j in self.neighbors}
        else:
            return                                         # lockstep: wait for the neighbours' angles of this tick
        self.pending = None
        raw = self.ko * (values.get(self.index + 1, 0.0) - values.get(self.index - 1, 0.0)) + self.digital_stiffness * dev
        torque = max(-self.tau_max, min(self.tau_max, raw))
        cmd = TorqueCommand(stamp=stamp, tick=tick, vertex=self.index, torque=torque, saturated=torque != raw)
        self.answered = {tick: cmd}
        self.torque_pub.publish(cmd)


def main() -> None:
    args = rclpy.utilities.remove_ros_args(sys.argv)[1:]
    if len(args) not in (1, 2):
        print('usage: python -m oddchain_nodes.examples.own_vertex INDEX [N_VERTICES] [--ros-args -p ko:=...]',
              file=sys.stderr)
        sys.exit(2)
    index, n = int(args[0]), int(args[1]) if len(args) > 1 else 1000
    rclpy.init()
    node = OwnVertex(index, n)
    try:
        while not node.links_matched():                    # the start-up order: torque writer last
            rclpy.spin_once(node, timeout_sec=0.02)
        torque_pub = node.create_publisher(TorqueCommand, f'/chain/v{index:02d}/torque', node.qos)
        while torque_pub.get_subscription_count() < 1:     # the bridge's reader, seen from the writer's side
            rclpy.spin_once(node, timeout_sec=0.02)
        node.torque_pub = torque_pub
        node._try_command()
        seen = time.monotonic()
        while time.monotonic() - seen < 1.0:               # until the bridge's encoder writer has gone
            rclpy.spin_once(node, timeout_sec=0.1)
            if node.enc_sub.get_publisher_count() >= 1:
                seen = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
