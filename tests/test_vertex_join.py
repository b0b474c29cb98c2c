"""A vertex's lockstep start and repeats, in one process over real DDS (oddchain_nodes.vertex_node).

Join (VertexNode.join) loses no torque computed while it joins.

The bridge sees a vertex's torque writer from its own side and may start tick 0 before that writer
has matched the bridge's reader from the vertex's side. The executor that join spins meanwhile runs
the encoder callback, so tick 0's torque can be computed then; a volatile writer never resends a
sample published before it matched, so the tick stalled for tick_timeout (a CI run's 2 s timeout).
Here the reader of the torques appears only after tick 0's reading has been handled, inside the
join: the torque must still arrive, once.

Resend: the bridge sends a tick's readings again after tick_resend without every torque; a vertex
answers a repeated reading with the same torque again, and an older tick's reading with nothing.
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


class Rig:
    """One vertex without neighbours (its torque needs only its own reading; ko = 0, digital stiffness
    0.01 N m/rad) and a probe node in its executor that plays the bridge."""

    def __init__(self, context):
        from oddchain_nodes.vertex_node import VertexNode
        self.vertex = VertexNode(context=context, parameter_overrides=[
            Parameter('index', value=0), Parameter('n_vertices', value=1), Parameter('neighbors', value=[-2]),
            Parameter('digital_stiffness', value=0.01), Parameter('clock', value='lockstep')])
        self.probe = rclpy.create_node('join_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.vertex)
        self.executor.add_node(self.probe)
        self.qos = control_qos('lockstep')
        self.got: list[TorqueCommand] = []
        self.enc = self.probe.create_publisher(EncoderReading, encoder_topic(0), self.qos)
        assert self.spin_until(lambda: self.enc.get_subscription_count() >= 1
                               and self.vertex._enc_sub.get_publisher_count() >= 1, 10.0)

    def torque_reader(self):
        return self.probe.create_subscription(TorqueCommand, torque_topic(0), self.got.append, self.qos)

    def reading(self, tick: int, dtheta: float) -> None:
        self.enc.publish(EncoderReading(tick=tick, vertex=0, raw_counts=0, angle=math.pi + dtheta))

    def spin_until(self, cond, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not cond() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return cond()

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.destroy_node()
        self.vertex.destroy_node()


@pytest.fixture
def rig(context):
    r = Rig(context)
    yield r
    r.close()


def test_a_torque_computed_while_the_vertex_joins_reaches_a_reader_that_matches_later(rig):
    rig.reading(0, 0.1)
    readers = []

    def reader_appears():                 # the bridge's torque reader, seen late by the vertex
        if rig.vertex.commands and not readers:
            readers.append(rig.torque_reader())
    rig.probe.create_timer(0.01, reader_appears)
    assert rig.vertex.join(rig.executor, timeout=10.0)
    assert rig.vertex.commands == 1 and rig.vertex.held_commands == 1     # computed during the join
    assert rig.spin_until(lambda: rig.got, 5.0), 'the torque computed while joining never arrived'
    rig.spin_until(lambda: len(rig.got) > 1, 0.3)
    assert [(m.tick, m.vertex) for m in rig.got] == [(0, 0)]
    assert rig.got[0].torque == pytest.approx(0.01 * 0.1)     # B_d * dtheta (torque_law)


def test_a_resent_reading_gets_the_same_torque_again_and_an_older_one_nothing(rig):
    rig.torque_reader()
    assert rig.vertex.join(rig.executor, timeout=10.0)
    rig.reading(0, 0.1)
    assert rig.spin_until(lambda: len(rig.got) == 1, 5.0)
    rig.reading(0, 0.3)                   # tick 0 again (a resend carries the same reading; this one
    assert rig.spin_until(lambda: len(rig.got) == 2, 5.0)     # differs, to show which torque is sent)
    rig.reading(1, 0.2)
    assert rig.spin_until(lambda: len(rig.got) == 3, 5.0)
    rig.reading(0, 0.1)                   # a reading older than the last tick answered
    rig.spin_until(lambda: len(rig.got) > 3, 0.3)
    assert [(m.tick, round(m.torque, 6)) for m in rig.got] == [(0, 0.001), (0, 0.001), (1, 0.002)]
    assert rig.vertex.commands == 2 and rig.vertex.resent_commands == 1
