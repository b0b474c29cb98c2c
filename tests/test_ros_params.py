"""Parameters typed on a command line: a float parameter takes an integer, anything else is refused
by name (sim_bridge.ros_params), in a node and at a node's command line."""
from __future__ import annotations

import subprocess
import sys

import pytest
import rclpy
from rclpy.parameter import Parameter

from sim_bridge.ros_params import declare_number, number_or_none

pytestmark = pytest.mark.integration


def _node(context, **overrides):
    return rclpy.create_node('param_probe', context=context,
                             parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_a_float_parameter_takes_an_integer_and_refuses_a_string(context):
    node = _node(context, scale=2, ratio=0.5, name='x')
    try:
        assert declare_number(node, 'scale', 1.0) == 2.0 and isinstance(declare_number(node, 'ratio', 1.0), float)
        assert declare_number(node, 'unset', 3.0) == 3.0
        with pytest.raises(ValueError, match=r"parameter name = 'x' is not allowed: must be a number"):
            declare_number(node, 'name', 1.0)
    finally:
        node.destroy_node()
    assert [number_or_none(v) for v in (1, 1.5, True, 'a', None)] == [1.0, 1.5, None, None, None]


def test_a_vertex_refuses_a_non_number_at_run_time_and_takes_an_integer(context):
    from oddchain_nodes.vertex_node import VertexNode

    node = VertexNode(context=context)
    try:
        bad = node.set_parameters([Parameter('ko', value='fast')])[0]
        assert not bad.successful and "ko = 'fast' is not allowed: must be a number" in bad.reason
        ok = node.set_parameters([Parameter('ko', value=2)])[0]
        assert ok.successful and node.ko == 2.0
    finally:
        node.destroy_node()


def test_a_node_given_a_bad_parameter_says_which_and_exits_2():
    r = subprocess.run([sys.executable, '-m', 'oddchain_nodes.loadgen', '--ros-args', '-p', 'scale:=abc'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "loadgen: parameter scale = 'abc' is not allowed: must be a number"
    assert 'Traceback' not in r.stderr


def test_a_vertex_without_a_hinge_writes_no_angle_or_torque_and_keeps_it_so(context):
    """The end vertex of a free end (the walker's foot) has no hinge angle: no angle writer, and after
    its join no torque writer, whose empty topics stood in every walker and crawler recording (0
    messages) and in ``topic list``. has_hinge is geometry: fixed at start, as the index is."""
    from rclpy.executors import SingleThreadedExecutor

    from oddchain_nodes.vertex_node import VertexNode

    node = VertexNode(context=context, parameter_overrides=[
        Parameter('index', value=5), Parameter('n_vertices', value=6), Parameter('has_hinge', value=False)])
    hinged = VertexNode(context=context, parameter_overrides=[
        Parameter('index', value=4), Parameter('n_vertices', value=6), Parameter('enabled', value=False)])
    ex = SingleThreadedExecutor(context=context)
    try:
        assert node.join(ex, 0.5) and hinged.join(ex, 0.1) is False     # no bridge: the hinged one times out
        assert [n for n, _t in node.get_publisher_names_and_types_by_node(node.get_name(), node.get_namespace())
                if n.startswith('/chain/v05/')] == []
        assert '/chain/v04/angle' in {n for n, _t in hinged.get_publisher_names_and_types_by_node(hinged.get_name(), hinged.get_namespace())}
        r = node.set_parameters([Parameter('has_hinge', value=True)])[0]
        assert not r.successful and 'has_hinge cannot change at run time' in r.reason
    finally:
        ex.shutdown()
        node.destroy_node()
        hinged.destroy_node()


def test_the_tracker_holds_its_markers_until_its_writer_has_matched_a_reader(context):
    """A sample written before its volatile writer has matched a reader never reaches that reader: the
    12 first markers of a recorded camera run were lost so (make test, 2026-12-25). The tracker holds
    them, the last HOLD_FRAMES, and sends them in order once its writer has matched the run's recorder
    (a run without one holds nothing)."""
    import time

    from rclpy.executors import SingleThreadedExecutor

    from oddchain_msgs.msg import TrackedMarkers
    from oddchain_nodes import tracker_node
    from sim_bridge.topic_names import MARKER_TOPIC

    node = tracker_node.TrackerNode(context=context, parameter_overrides=[Parameter('recorders', value=1)])
    reader = rclpy.create_node('markers_reader', context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    ex.add_node(reader)
    try:
        node._pub = node.create_publisher(TrackedMarkers, MARKER_TOPIC, tracker_node.MARKERS_DEPTH)
        n_early = tracker_node.HOLD_FRAMES + 3
        for i in range(n_early):                       # no reader yet: held, the 3 oldest let go
            node._send(TrackedMarkers(frame=i))
        assert node.stats()['markers_unsent'] == 3 + tracker_node.HOLD_FRAMES
        got = []
        reader.create_subscription(TrackedMarkers, MARKER_TOPIC, lambda m: got.append(m.frame),
                                   tracker_node.MARKERS_DEPTH)
        deadline = time.monotonic() + 10
        while node._pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert node._pub.get_subscription_count() == 1
        node._send(TrackedMarkers(frame=n_early))          # matched: the held go first, then this one
        deadline = time.monotonic() + 10
        while len(got) < tracker_node.HOLD_FRAMES + 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert got == list(range(3, n_early + 1))
        st = node.stats()
        assert st['markers_held'] == tracker_node.HOLD_FRAMES and st['markers_unsent'] == 3
    finally:
        ex.shutdown()
        reader.destroy_node()
        node.destroy_node()
    unrecorded = tracker_node.TrackerNode(context=context)       # no recorder: sent at once, no reader or not
    try:
        unrecorded._pub = unrecorded.create_publisher(TrackedMarkers, MARKER_TOPIC, tracker_node.MARKERS_DEPTH)
        unrecorded._send(TrackedMarkers(frame=0))
        st = unrecorded.stats()
        assert not unrecorded._held and st['markers_held'] == 0 and st['markers_unsent'] == 0
    finally:
        unrecorded.destroy_node()
