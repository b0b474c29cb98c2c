"""A vertex's join (oddchain_nodes.vertex_node.VertexNode.join) loses no torque computed while it joins.

The bridge sees a vertex's torque writer from its own side and may start tick 0 before that writer
has matched the bridge's reader from the vertex's side. The executor that join spins meanwhile runs
the encoder callback, so tick 0's torque can be computed then; a volatile writer never resends a
sample published before it matched, so the tick stalled for tick_timeout (a CI run's 2 s timeout).
Here the reader of the torques appears only after tick 0's reading has been handled, inside the
join: the torque must still arrive, once.
"""
from __future__ import annotations

import math
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from oddchain_msgs.msg import EncoderReading, TorqueCommand
from sim_bridge.topics import control_qos, encoder_topic, torque_topic

pytestmark = pytest.mark.integration


def _spin_until(executor, cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return cond()


def test_a_torque_computed_while_the_vertex_joins_reaches_a_reader_that_matches_later(context):
    from oddchain_nodes.vertex_node import VertexNode

    # One vertex without neighbours: its torque needs only its own reading (ko = 0: digital stiffness).
    vertex = VertexNode(context=context, parameter_overrides=[
        Parameter('index', value=0), Parameter('n_vertices', value=1), Parameter('neighbors', value=[-2]),
        Parameter('digital_stiffness', value=0.01), Parameter('clock', value='lockstep')])
    probe = rclpy.create_node('join_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(vertex)
    executor.add_node(probe)
    qos = control_qos('lockstep')
    got: list[TorqueCommand] = []
    readers = []
    try:
        enc = probe.create_publisher(EncoderReading, encoder_topic(0), qos)
        assert _spin_until(executor, lambda: enc.get_subscription_count() >= 1
                           and vertex._enc_sub.get_publisher_count() >= 1, 10.0)
        msg = EncoderReading(tick=0, vertex=0, raw_counts=0, angle=math.pi + 0.1)
        enc.publish(msg)

        def reader_appears():                 # the bridge's torque reader, seen late by the vertex
            if vertex.commands and not readers:
                readers.append(probe.create_subscription(TorqueCommand, torque_topic(0), got.append, qos))
        probe.create_timer(0.01, reader_appears)
        assert vertex.join(executor, timeout=10.0)
        assert vertex.commands == 1 and vertex.held_commands == 1     # computed during the join
        assert _spin_until(executor, lambda: got, 5.0), 'the torque computed while joining never arrived'
        _spin_until(executor, lambda: len(got) > 1, 0.3)
        assert [(m.tick, m.vertex) for m in got] == [(0, 0)]
        assert got[0].torque == pytest.approx(0.01 * 0.1)     # B_d * dtheta (torque_law)
    finally:
        executor.shutdown()
        probe.destroy_node()
        vertex.destroy_node()
