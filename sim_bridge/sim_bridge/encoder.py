"""Absolute angle encoder model (pure): angle [rad] <-> raw counts, as the bridge publishes them.

Both the bridge node and the in-process (local) transport quantise through these two functions, so
the vertex controllers see identical angles in either mode.
"""
from __future__ import annotations

import math

#: A 12-bit absolute encoder (AS5600-class), the default of the emulated vertices.
DEFAULT_COUNTS_PER_REV = 4096


def angle_to_counts(theta: float, counts_per_rev: int = DEFAULT_COUNTS_PER_REV) -> int:
    """Hinge angle theta [rad] -> raw reading [counts], in [0, counts_per_rev)."""
    return int(round(theta * counts_per_rev / (2.0 * math.pi))) % counts_per_rev


def counts_to_angle(counts: int, counts_per_rev: int = DEFAULT_COUNTS_PER_REV) -> float:
    """Raw reading [counts] -> angle [rad] in [0, 2 pi)."""
    return counts * (2.0 * math.pi) / counts_per_rev


def quantise(theta: float, counts_per_rev: int = DEFAULT_COUNTS_PER_REV) -> float:
    return counts_to_angle(angle_to_counts(theta, counts_per_rev), counts_per_rev)
