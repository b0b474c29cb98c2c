"""The ``main()`` every oddchain node process shares: init, build the node, run it, tidy up.

Ctrl-C / SIGTERM (rclpy's handlers) end the run quietly; ``on_exit`` runs before the node is
destroyed (e.g. the tracker writes its stats), also after an interrupt.

Real-time scheduling: with ``ODDCHAIN_RT_PRIORITY=P`` (1-99) in its environment (the launcher sets it
for the bridge and the vertices when a run has ``rt_priority``), the process switches itself to
SCHED_FIFO priority P before rclpy starts, so that the DDS threads it creates inherit it, as a
real-time control loop would run. Without the privilege (CAP_SYS_NICE) it says so once on stderr
and runs with normal scheduling. Linux keeps 5 % of the CPU for normal tasks
(``sched_rt_runtime_us``), and every loop of ours blocks in a wait, so a FIFO run cannot starve the
machine.
"""
from __future__ import annotations

from typing import Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException


def use_rt_priority() -> int:
    """Apply ODDCHAIN_RT_PRIORITY (SCHED_FIFO); returns the priority in effect (0: normal)."""
    import os
    import sys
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
    use_rt_priority()
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        (body or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
