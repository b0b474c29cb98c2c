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

