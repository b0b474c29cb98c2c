"""The pure half of ``oddchain topic | node | param | kick`` (``oddchain_nodes.live``): no ROS here.

The package index has no ros2cli wheels (DESIGN.md, environment facts), so a researcher cannot
``ros2 topic echo /chain/state`` or ``ros2 param set`` a running emulation. ``oddchain_nodes.live``
does those few things with rclpy; this module holds what can be tested without DDS:

* :func:`message_to_dict`: any rosidl message as plain Python (nested messages as dicts, arrays as
  lists; a sequence longer than ``max_array`` is summarised as ``'<float64[2073600]>'``, as
  ``ros2 topic echo --no-arr`` would spare the terminal a camera frame);
* :func:`to_yaml_block`: that dict as the indented ``key: value`` block ros2 echo prints;
* :func:`parse_value`: a command-line value as ``ros2 param set`` reads it (YAML scalars:
  ``0.01`` a float, ``3`` an int, ``true`` a bool, ``[1, 2]`` a list, anything else a string);
* :func:`rate_stats`: the rate of a topic from its receipt times, the fields ``ros2 topic hz`` prints
  (average rate, min / max / std of the intervals, the window).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import yaml

# numpy is imported where it is used: the command line's parser loads this module (live.py), and
# numpy was half of every command's parser time (0.08 of 0.16 s).

#: Sequences longer than this are summarised by their type and length (unless ``max_array`` is None).
DEFAULT_MAX_ARRAY = 64


def _is_message(value) -> bool:
    return hasattr(type(value), 'get_fields_and_field_types')


def message_to_dict(msg, max_array: int | None = DEFAULT_MAX_ARRAY) -> dict:
    """``msg`` (a rosidl message instance) as a dict, fields in their declared order."""
    out = {}
    for name, ftype in type(msg).get_fields_and_field_types().items():
        out[name] = _value(getattr(msg, name), ftype, max_array)
    return out


def _value(v, ftype: str, max_array: int | None) -> Any:
    import numpy as np
    if _is_message(v):
        return message_to_dict(v, max_array)
    if isinstance(v, (bytes, bytearray)) or (hasattr(v, '__len__') and not isinstance(v, str)):
        seq = list(v) if not isinstance(v, np.ndarray) else v.tolist()
        if max_array is not None and len(seq) > max_array:
            return f'<{_element_type(ftype)}[{len(seq)}]>'
        return [message_to_dict(x, max_array) if _is_message(x) else _scalar(x) for x in seq]
    return _scalar(v)


def _element_type(ftype: str) -> str:
    """The element type of a rosidl field type: 'sequence<double>' -> 'double', 'uint8[4]' -> 'uint8'."""
    if ftype.startswith('sequence<'):
        ftype = ftype[len('sequence<'):].split(',', 1)[0].rstrip('>')
    return ftype.split('[', 1)[0]


def _scalar(x):
    import numpy as np
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, bytes) and len(x) == 1:       # a rosidl byte / char field
        return x[0]
    return x


def to_yaml_block(d: dict) -> str:
    """The dict as ros2 echo's block: ``key: value`` lines, nested messages indented by two spaces."""
    return yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=100).rstrip('\n')


def parse_value(text: str):
    """A parameter value from the command line, read as a YAML scalar or list (as ros2 param set)."""
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if v is None or isinstance(v, dict):
        return text
    if isinstance(v, list):
        kinds = {type(x) for x in v}
        if not v or len(kinds) != 1 or kinds - {bool, int, float, str}:
            raise ValueError(f'value {text!r} is not allowed: a list must be non-empty and of one type '
                             '(bools, integers, floats or strings)')
    return v


def rate_stats(times: Sequence[float], window_s: float) -> dict:
    """Rate of a topic from its messages' receipt times [s, monotonic]: ``count``, ``rate_hz`` (over
    the intervals), ``min_s`` / ``max_s`` / ``std_s`` of the intervals, ``window_s`` listened."""
    import numpy as np
    t = np.asarray(times, dtype=float)
    out = {'count': int(t.size), 'window_s': float(window_s)}
    if t.size < 2:
        out.update(rate_hz=0.0, min_s=math.nan, max_s=math.nan, std_s=math.nan)
        return out
    dt = np.diff(t)
    out.update(rate_hz=float(1.0 / dt.mean()), min_s=float(dt.min()), max_s=float(dt.max()), std_s=float(dt.std()))
    return out
