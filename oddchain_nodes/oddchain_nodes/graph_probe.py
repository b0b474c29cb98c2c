"""The launcher's look at the DDS graph, in a process of its own.

``python -m oddchain_nodes.graph_probe NAME ...`` makes one participant, waits until every node NAME
(``/chain/v00``, ...) is on the graph and prints ``ready``; until then it prints ``missing NAME ...``
whenever the missing set changes. Then it destroys its participant and exits.

Why a process: the launcher used to make this participant in its own process and destroy it once
the graph was complete, while the run's processes were still discovering one another. A fresh-clone
CI run (2026-12-25) hung there for good: pytest's main thread in ``rcl_node_fini`` ->
``rmw_fastrtps_shared_cpp::destroy_participant`` -> ``DomainParticipant::set_listener`` (a timed wait
that never ended) while a Fast DDS receive thread of the same participant waited for a mutex in
``on_reader_discovery`` (a 22-vertex wave run; gdb stacks by tests/watchdog.py). Fast DDS has
known deadlocks of this kind in participant and entity destruction. Here the launcher never owns a
participant: a probe that does not end by itself is stopped (SIGTERM, then SIGKILL:
``Launcher._end_probe``), and the launch goes on. The probe starts before the nodes (it takes a
process start and rclpy's import, ~1-2 s here); a very short run can end before it has seen them all,
which a launch takes as it did before (the main node finished).
"""
from __future__ import annotations

import signal
import sys
import time

#: [s] between two looks at the graph.
POLL_S = 0.05


def node_names(node) -> set[str]:
    """The fully qualified names of the nodes on the graph as ``node`` sees it."""
    return {(ns.rstrip('/') + '/' + n) if ns != '/' else '/' + n for n, ns in node.get_node_names_and_namespaces()}


def _exit(_signum, _frame) -> None:
    raise SystemExit(0)


def main(argv: list[str] | None = None) -> int:
    """SIGTERM (the launcher's, when it is done with the probe before the graph was complete: a very
    short run, a failed launch) ends it as cleanly as ``ready`` does: its participant destroyed, so
    that its Fast DDS SHM files go with it (SIGTERM's default action left ~25 files a run)."""
    want = set(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _exit)
    from .dds_profile import use_profile
    use_profile()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .take_loop import shut_down_rclpy
    rclpy.init(args=['--ros-args', '--disable-rosout-logs', '--log-level', 'error'],
               signal_handler_options=SignalHandlerOptions.NO)     # SIGINT, SIGTERM: Python's handlers
    node = None
    try:
        node = rclpy.create_node('oddchain_launcher', enable_rosout=False, start_parameter_services=False)
        said = None
        while True:
            missing = sorted(want - node_names(node))
            if not missing:
                print('ready', flush=True)
                break
            if missing != said:
                print('missing ' + ' '.join(missing), flush=True)
                said = missing
            time.sleep(POLL_S)
    except (KeyboardInterrupt, SystemExit):
        pass
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)     # a second one ends it at once
        if node is not None:
            node.destroy_node()
        shut_down_rclpy()
    return 0


if __name__ == '__main__':
    sys.exit(main())
