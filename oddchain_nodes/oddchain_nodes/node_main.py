"""The ``main()`` every oddchain node process shares: init, build the node, run it, tidy up; and the
small ROS helpers the nodes share (waiting for matched subscribers, real-time scheduling).

A node whose parameters are refused at construction (a ValueError naming the parameter) prints that
one line on stderr and exits with status 2. A vertex whose controller fails during the run
(``sim_bridge.controller.ControllerError``) prints that one line and exits with status 3. Ctrl-C /
SIGTERM (rclpy's handlers) end the run quietly, and so does an error raised because a signal shut
the context down (while the node was being built, say), with one line; ``on_exit`` runs before the
node is destroyed (e.g. the tracker writes its stats), also after an interrupt.

Real-time scheduling: with ``ODDCHAIN_RT_PRIORITY=P`` (1-99) in its environment (the launcher sets it
for the bridge and the vertices when a run has ``rt_priority``), the process switches itself to
SCHED_FIFO priority P before rclpy starts, so that the DDS threads it creates inherit it, as a
real-time control loop would run. Without the privilege (CAP_SYS_NICE) it says so once on stderr
and runs with normal scheduling. Linux keeps 5 % of the CPU for normal tasks
(``sched_rt_runtime_us``), and every loop of ours blocks in a wait, so a FIFO run cannot starve the
machine.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Callable, Optional

import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException

from sim_bridge.controller import ControllerError

from .launcher import end_process, stacks_on_signal
from .take_loop import shut_down_rclpy


def wait_for_subscribers(pubs: list, timeout: float, settle: float = 0.3) -> int:
    """Wait until every publisher has a matched subscriber (at most ``timeout`` s), then ``settle`` s.

    Matched counts, not the graph: a subscriber can be listed before its reader has matched ours,
    and a reliable message sent before the match is not delivered to it. Returns how many
    publishers still have none."""
    deadline = time.monotonic() + timeout
    while True:
        left = sum(1 for p in pubs if p.get_subscription_count() < 1)
        if left == 0:
            time.sleep(settle)                        # let the matched endpoints finish their handshake
            return 0
        if time.monotonic() >= deadline:
            return left
        time.sleep(0.02)


#: [s] the bridge's writer gone this long: the run has ended (a vertex run on its own exits, a
#: recorder that joined stops; the bridge exits only once every reader has acknowledged its last state).
BRIDGE_GONE_S = 1.0


class Departure:
    """Whether something once present (a matched writer) has now been absent for ``seconds``: how a
    process that joined a run notices that the run has ended. ``present_now``: count it as just seen."""

    def __init__(self, seconds: float = BRIDGE_GONE_S, present_now: bool = False) -> None:
        self.seconds = seconds
        self.seen: Optional[float] = time.monotonic() if present_now else None

    def gone(self, present: bool) -> bool:
        now = time.monotonic()
        if present:
            self.seen = now
            return False
        return self.seen is not None and now - self.seen >= self.seconds


#: [s] how long one look of :func:`wait_for_acks` blocks: a signal is acted on between looks.
ACK_LOOK_S = 0.1


def wait_for_acks(pubs: list, timeout: float, stop: Callable[[], bool] | None = None) -> list[str]:
    """Wait (at most ``timeout`` s in all) until every matched reader has acknowledged the samples of
    each publisher; returns the topics whose samples are not all acknowledged. A writer's samples die
    with its process, so a process that ends right after its last publish must wait for this. Best-effort
    writers count as acknowledged.

    It looks every ``ACK_LOOK_S``: a wait of Fast DDS's blocks in C, where Python raises no
    KeyboardInterrupt, so a Ctrl-C during one long wait came only when it ended (up to ``timeout``).
    ``stop()`` true (e.g. the context is down) ends the wait too; the topics not yet acknowledged are
    returned."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    left = list(pubs)
    while left:
        look = min(ACK_LOOK_S, max(0.0, deadline - time.monotonic()))
        left = [p for p in left if not p.wait_for_all_acked(Duration(nanoseconds=int(look * 1e9)))]
        if time.monotonic() >= deadline or (stop is not None and stop()):
            break
    return [p.topic_name for p in left]


def use_rt_priority() -> int:
    """Apply ODDCHAIN_RT_PRIORITY (SCHED_FIFO); returns the priority in effect (0: normal)."""
    prio = int(os.environ.get('ODDCHAIN_RT_PRIORITY', '0') or 0)
    if prio <= 0:
        return 0
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (PermissionError, OSError) as exc:
        print(f'oddchain: SCHED_FIFO priority {prio} refused ({exc}); running with normal scheduling',
              file=sys.stderr, flush=True)
        return 0
    return prio


def run_node(factory: Callable[[], object], body: Optional[Callable[[object], None]] = None,
             on_exit: Optional[Callable[[object], None]] = None, args=None) -> None:
    from .dds_profile import SEGMENT_ENV, env_count, use_profile
    stacks_on_signal()
    use_rt_priority()
    try:                       # a segment (a recorded run's bridge and vertices), an announcement period
        use_profile(segment_bytes=env_count(SEGMENT_ENV), with_run=True)   # asked for; a node that set its own sizes keeps them
    except ValueError as exc:
        print(f'{Path(sys.argv[0]).stem}: {exc}', file=sys.stderr, flush=True)
        sys.exit(2)
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except (ValueError, InvalidParameterTypeException) as exc:    # a bad parameter: say which, no traceback
            print(f'{Path(sys.argv[0]).stem}: {exc}', file=sys.stderr, flush=True)
            shut_down_rclpy()
            sys.exit(2)
        (body or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ControllerError as exc:                   # a user's control law failed: say so, no traceback
        print(f'{Path(sys.argv[0]).stem}: {exc}', file=sys.stderr, flush=True)
        sys.exit(3)
    except Exception as exc:
        if rclpy.ok():
            raise
        # A signal shut the context down while the node was being built or was publishing (the
        # launcher stopped a start-up): "context is invalid" is its consequence, not a fault. The
        # error is named in one line all the same: an error of ours raised after the signal looks the same.
        first = str(exc).splitlines()[0] if str(exc) else ''
        print(f'{Path(sys.argv[0]).stem}: stopped (context shut down by a signal): {type(exc).__name__}: {first}',
              file=sys.stderr, flush=True)
    finally:
        if node is not None and on_exit is not None:
            on_exit(node)
        shut_down_rclpy(node)
        end_process()             # the quick exit (launcher.end_process)
