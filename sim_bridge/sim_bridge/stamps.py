"""Conversions between seconds (SI, float) and ``builtin_interfaces/Time`` stamps, at the message edge."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time


def time_msg(seconds: float) -> Time:
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9
