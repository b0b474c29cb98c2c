"""How far a run has got, for the terminal that started it: the bridge writes it, the launcher reads it.

The bridge runs in its own process and logs to a file, so ``oddchain run`` over DDS would otherwise
show nothing between "[launcher] ready" and the summary (minutes, for a long realtime run). The
bridge (``progress_file`` parameter) writes ``TICK TOTAL`` into a small file of the run's work dir at
most every :data:`INTERVAL_S` of wall-clock time, and once at the last tick; ``dds_run`` reads it while
it supervises the launch and draws the same bar as a local run. Pure: no ROS.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Optional

#: [s] of wall-clock time between two writes (a tick costs one clock read otherwise).
INTERVAL_S = 0.2


class ProgressFile:
    """Writer: ``update(tick)`` after each tick."""

    def __init__(self, path: str | Path, total: int, interval_s: float = INTERVAL_S) -> None:
        self.path, self.total, self.interval_s = Path(path), int(total), interval_s
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._last = -float('inf')

    def update(self, tick: int) -> None:
        now = time.monotonic()
        if now - self._last < self.interval_s and tick < self.total:
            return
        self._last = now
        line = f'{int(tick)} {self.total}\n'.encode().ljust(32)      # fixed length: a reader never sees half
        os.pwrite(self._fd, line, 0)

    def close(self) -> None:
        os.close(self._fd)


def read_progress(path: str | Path) -> Optional[tuple[int, int]]:
    """(tick, total) as last written, or None (no file yet, or nothing in it)."""
    try:
        parts = Path(path).read_bytes().split()
    except OSError:
        return None
    if len(parts) != 2:
        return None
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        return None
