"""A lockstep run's pace against its recorders (pure: no ROS; the bridge is its shell).

A lockstep run ticks as fast as DDS allows (~500 ticks/s for the truss here), so a recorder held up
for a second (a loaded machine, a stopped process) fell ~500 ticks behind: its senders reclaimed the
oldest buffers of their SHM segments and its reader history overflowed, and it lost samples. So
the bridge keeps within ``lag_ticks`` of the slowest recorder it knows of.

How the pieces fit:

* Every recorder of ours (``recorder_node.RecorderNode``: the run's own, ``run --record``, and one
  that joined the run, ``oddchain record``) publishes ``oddchain_msgs/RecorderProgress`` on
  ``topics.RECORDER_PROGRESS_TOPIC`` about 50 times a second: its name and the tick of the last
  ``/chain/state`` it has taken; and once, as it stops, that it leaves, on
  ``topics.RECORDER_LEAVING_TOPIC`` (reliable, kept until taken, acknowledged before it exits).
* The bridge hands each progress word to :meth:`RecorderPace.heard`, each leaving word to
  :meth:`RecorderPace.leaves`, and calls :meth:`RecorderPace.keep_behind`
  before every lockstep tick, which spins the node (``spin``) until the slowest recorder has taken
  the state of tick ``n - lag_ticks``.
* The run's own recorder is ``expected`` from the start (at tick -1), so the run waits for it even
  before its first word. A recorder that joins counts from its first word; one that leaves, from
  then on, not.
* A recorder that is gone (killed: it said nothing) is not waited for: while the run waits for a
  recorder that has not got further for ``GONE_CHECK_S``, it asks ``alive(name)`` (the bridge checks
  the recorder's process where it runs on the same host), and drops one that is not, once one more
  ``spin`` has not brought its leaving word (a recorder ends only after that word is in our reader).
* A recorder that has not got further for ``wait_s`` while the run waits for it is given up (the
  run must not hang on a recorder that hangs, or that is gone on another host): it is named once
  through ``warn`` and not waited for again, the others still are.

``summary()`` is the bridge's ``recorder_waits``: the waits (``ticks``, ``seconds``), the most ticks
the run went on ahead of the slowest recorder (``max_ahead_ticks``), every recorder heard of
(``recorders``), those found gone (``gone``) and those given up (``gave_up_on``, and ``gave_up``
whether any).
"""
from __future__ import annotations

import os
import time
from typing import Callable, Iterable

#: [ticks] how far a lockstep run may get ahead of the slowest of its recorders (the run's own and
#: any that joined). A lockstep run ticks as fast as DDS allows
#: (~500 ticks/s for the truss here), so a recorder held up for a second (a loaded machine) fell
#: ~500 ticks behind: its senders reclaimed the oldest buffers of their SHM segments
#: (``dds_profile.segment_for``: a vertex's holds ~600 ticks, the truss's bridge ~300), and a 2.5 s
#: pause lost 500-670 of every vertex's angles and torques (2026-12-21). The bridge now waits.
RECORDER_LAG_TICKS = 200
#: [s] the longest the run waits for a recorder that gets no further; after that it stops waiting for
#: that one (a recorder that hangs must not hang the run) and says so once.
RECORDER_WAIT_S = 5.0
#: [s] a recorder waited for that has not got further for this long is asked after (``alive``).
GONE_CHECK_S = 0.2


class RecorderPace:
    def __init__(self, lag_ticks: int, wait_s: float, expected: Iterable[str] = (),
                 clock: Callable[[], float] = time.monotonic) -> None:
        if lag_ticks < 1 or not wait_s > 0:
            raise ValueError(f'lag_ticks = {lag_ticks}, wait_s = {wait_s}: need >= 1 and > 0')
        self.lag_ticks, self.wait_s, self.clock = int(lag_ticks), float(wait_s), clock
        now = clock()
        #: name -> [last tick taken, time it last got further] of the recorders waited for
        self.at: dict[str, list] = {name: [-1, now] for name in expected}
        self.recorders: list[str] = list(self.at)
        self.gave_up_on: list[str] = []
        self.left: list[str] = []
        self.gone: list[str] = []
        self.ticks = 0
        self.seconds = 0.0
        self.max_ahead = 0

    def heard(self, name: str, tick: int) -> None:
        """A recorder's word: it has taken the state of ``tick``."""
        if self._done_with(name):
            return
        entry = self.at.setdefault(name, [tick, self.clock()])
        if tick > entry[0]:
            entry[0], entry[1] = tick, self.clock()

    def leaves(self, name: str) -> None:
        """A recorder's last word: it stops, and is not waited for again (a progress word of it still
        on its way is ignored)."""
        if self._done_with(name):
            return
        self.at.pop(name, None)
        self.left.append(name)

    def _done_with(self, name: str) -> bool:
        """Whether ``name`` is done with (it left, is gone or was given up); one not heard of before is
        added to ``recorders``."""
        if name in self.gave_up_on or name in self.left or name in self.gone:
            return True
        if name not in self.recorders:
            self.recorders.append(name)
        return False

    def slowest(self) -> tuple[str, int] | None:
        """The recorder furthest behind, and its tick; None: no recorder to wait for."""
        if not self.at:
            return None
        name = min(self.at, key=lambda k: self.at[k][0])
        return name, self.at[name][0]

    def keep_behind(self, n: int, spin: Callable[[], None], warn: Callable[[str], None],
                    alive: Callable[[str], bool] = lambda name: True) -> None:
        """Before tick ``n``: ``spin()`` (which delivers the recorders' words to :meth:`heard`) until
        the slowest recorder has taken the state of tick ``n - lag_ticks``; dropping one that has not
        got further for GONE_CHECK_S and is not ``alive``, and giving up on one that has not got
        further for ``wait_s``."""
        slow = self.slowest()
        if slow is not None and n - slow[1] > self.lag_ticks:
            t0 = self.clock()
            while slow is not None and n - slow[1] > self.lag_ticks:
                name, tick = slow
                stuck = self.clock() - max(t0, self.at[name][1])
                if stuck > GONE_CHECK_S and not alive(name):
                    # A recorder ends once its leaving word is acknowledged, i.e. in our reader: a spin
                    # now takes it if it said one. Without this spin a bridge held up while a recorder
                    # left took it for gone: on resuming, the word was acknowledged by DDS's threads and
                    # the recorder had ended before this loop had spun again (CI, 2026-12-25).
                    spin()
                    if name in self.at:
                        self.at.pop(name)
                        self.gone.append(name)
                        warn(f'tick {n}: the recorder {name} is gone (at tick {tick}, without a word); '
                             'the run no longer waits for it')
                elif stuck > self.wait_s:
                    self.at.pop(name)
                    self.gave_up_on.append(name)
                    warn(f'tick {n}: the recorder {name} is still at tick {tick} after {self.wait_s:g} s; '
                         'the run no longer waits for it')
                else:
                    spin()
                slow = self.slowest()
            self.ticks += 1
            self.seconds += self.clock() - t0
        if slow is not None:
            self.max_ahead = max(self.max_ahead, n - slow[1])

    def summary(self) -> dict:
        return {'ticks': self.ticks, 'seconds': round(self.seconds, 3), 'max_ahead_ticks': self.max_ahead,
                'recorders': list(self.recorders), 'gone': list(self.gone), 'gave_up_on': list(self.gave_up_on),
                'gave_up': bool(self.gave_up_on)}


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is still there (a zombie counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:            # another user's: there
        return True
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return True
