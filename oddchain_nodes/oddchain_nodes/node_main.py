"""The ``main()`` every oddchain node process shares: init, build the node, run it, tidy up.

Ctrl-C / SIGTERM (rclpy's handlers) end the run quietly; ``on_exit`` runs before the node is
destroyed (e.g. the tracker writes its stats), also after an interrupt.
"""
from __future__ import annotations

from typing import Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(factory: Callable[[], object], body: Optional[Callable[[object], None]] = None,
             on_exit: Optional[Callable[[object], None]] = None, args=None) -> None:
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
