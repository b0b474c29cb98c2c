"""Named units at the command line's edge: a number with a unit suffix, turned into SI once.

Scenario files, the engine, every message and every result are SI. But a researcher who reads the
paper or drives the robot thinks of two kinds of value in other units:

* the motors' digital gains in **bits** (paper Methods: 846 mN m/rad per bit,
  ``sim_bridge.torque_law.bits_to_si``). The truss protocol is given in bits (-0.0035 to 0.0035 bit
  in steps of 0.0002 bit) and the walker's ko of 8.46 mN m/rad is 0.01 bit;
* angles in **degrees** (a tilt of 5 deg).

So wherever a value is read from text (``--set``, a scenario file, a schedule's ``set``, ``sweep
--values`` / ``--range``, ``param set``, ``stability --from-ko`` / ``--ko-range``), ``0.01bit`` and ``5deg`` (a space before the unit is
allowed) are read as the SI value, and only for the fields in :data:`UNITS`. A unit on another
field is refused with the field, the value and the fields that unit fits. Nothing else changes: a
run records and reports the SI value.
"""
from __future__ import annotations

import math
import re
from typing import Optional

from sim_bridge.physics.params import ParameterError
from sim_bridge.torque_law import bits_to_si

#: unit suffix -> (what it measures, the fields that take it, the conversion to SI).
UNITS = {
    'bit': ('a motor gain, 846 mN m/rad per bit', ('ko', 'digital_stiffness'), bits_to_si),
    'deg': ('an angle', ('tilt', 'theta0'), math.radians),
}

_SUFFIXED = re.compile(r'^\s*([-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)\s*([A-Za-z]+)\s*$')


def suffixed(key: str, text: str) -> Optional[float]:
    """The SI value of ``text`` when it is a number with a unit suffix (``0.01bit``), else None.

    ``key`` is the field (the last part of a dotted name such as ``schedule[0].set.ko`` counts). A
    suffix that is not a unit of :data:`UNITS`, or a unit the field does not take, raises
    :class:`ParameterError` naming the field, the value and what is allowed."""
    m = _SUFFIXED.match(text)
    if not m:
        return None
    number, unit = float(m.group(1)), m.group(2)
    field = key.rsplit('.', 1)[-1]
    if unit not in UNITS:
        raise ParameterError(f'{key} = {text!r} is not allowed: unknown unit {unit!r} (SI, or one of '
                             + ', '.join(f'{u} for {", ".join(fields)}' for u, (_, fields, _) in UNITS.items())
                             + ')')
    what, fields, to_si = UNITS[unit]
    if field not in fields:
        raise ParameterError(f'{key} = {text!r} is not allowed: {unit} ({what}) is for '
                             f'{", ".join(fields)} only; give {field} in SI units')
    return float(to_si(number))


def number(key: str, text: str) -> float:
    """``text`` as a float in SI units: a plain number, or one with a unit :func:`suffixed` takes."""
    value = suffixed(key, text)
    if value is not None:
        return value
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f'{key} = {text!r} is not allowed: expected a number (SI units'
                             + ''.join(f', or {u} for {"/".join(f)}' for u, (_, f, _) in UNITS.items()
                                       if key.rsplit('.', 1)[-1] in f) + ')') from None


def arg_type(key: str):
    """An argparse ``type=`` that reads a number for the field ``key`` with :func:`number` (``--from-ko
    0.01bit``); a bad one is argparse's usage error (exit 2) with :func:`number`'s reason."""
    import argparse

    def parse(text: str) -> float:
        try:
            return number(key, text)
        except ParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = key
    return parse
