"""Declaring ROS parameters that people type on a command line.

rclpy fixes a parameter's type from its default: a parameter declared with 1.0 refuses
``-p scale:=2`` (an INTEGER) with ``InvalidParameterTypeException``. :func:`declare_number` declares
a floating-point parameter that takes an integer too, and refuses anything that is not a number with
the parameter's name and value. :func:`number_or_none` is the check for a set-parameters callback.
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor


def number_or_none(value) -> float | None:
    """``value`` as a float if it is an int or a float (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def declare_number(node, name: str, default: float) -> float:
    """Declare ``name`` (default ``default``) accepting integers and floats; returns it as a float."""
    value = node.declare_parameter(name, float(default), ParameterDescriptor(dynamic_typing=True)).value
    number = number_or_none(value)
    if number is None:
        raise ValueError(f'parameter {name} = {value!r} is not allowed: must be a number')
    return number
