"""How far a run has got, for the terminal that started it: the bridge writes it, the launcher reads it.

The bridge runs in its own process and logs to a file, so ``oddchain run`` over DDS would otherwise
show nothing between "[launcher] ready" and the summary (minutes, for a long realtime run). The
bridge (``progress_file`` parameter) writes ``TICK TOTAL`` into a small file of the run's work dir at
most every :data:`INTERVAL_S` of wall-clock time, and once at the last tick; ``dds_run`` reads it while
it supervises the launch and draws the same bar as a local run. Pure: no ROS.

The same file tells the launcher when a run is stuck (:class:`StallWatch`): a bridge whose tick has
not moved for ``timeout`` s, or that has not ended ``timeout`` s after its last tick, is held up
somewhere (a deadlock in native code, a stopped process). ``dds_run`` then asks every node for its
stacks and stops the run with an error that says so, where it used to wait forever. Before its
first tick the bridge has bounds of its own (the graph's and tick 0's timeouts), so the watch starts
at the first reading.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable, Optional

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


#: [s] a run's tick may stand still beyond its own ``tick_timeout`` (default 2 s: how long a lockstep
#: tick waits for a vertex that does not answer, once) before the run counts as stuck (``oddchain run
#: --stall-timeout``): a lockstep tick takes milliseconds.
STALL_TIMEOUT_S = 60.0


class StallWatch:
    """Judges a run stuck from its progress readings: ``look(reading)`` with each
    :func:`read_progress` result returns None, or once stuck, what is stuck (a sentence).

    Stuck means standing still ``timeout`` + ``grace`` s (the grace: a lockstep tick's own wait for a
    vertex that does not answer, ``tick_timeout``). Any change of the tick counts as progress (a live
    reset may set it back). ``timeout`` None or <= 0: never stuck, whatever the grace."""

    def __init__(self, timeout: Optional[float], grace: float = 0.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout = float(timeout) + float(grace) if timeout and timeout > 0 else None
        self.clock = clock
        self._last: Optional[tuple[int, int]] = None
        self._since = 0.0

    def look(self, reading: Optional[tuple[int, int]]) -> Optional[str]:
        if self.timeout is None or reading is None:
            return None
        now = self.clock()
        if reading != self._last:
            self._last, self._since = reading, now
            return None
        still = now - self._since
        if still < self.timeout:
            return None
        tick, total = reading
        if tick >= total:
            return f'the bridge has not ended {still:.0f} s after its last tick ({total})'
        return f'the bridge\'s tick has stood at {tick} of {total} for {still:.0f} s'
