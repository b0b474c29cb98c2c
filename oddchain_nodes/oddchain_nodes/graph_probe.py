"""The launcher's look at the DDS graph, in a process of its own.

``python -m oddchain_nodes.graph_probe NAME ...`` makes one participant (node ``/oddchain_launcher``),
prints ``up``, then ``missing NAME ...`` whenever the set of nodes NAME (``/chain/v00``, ...) not yet
on the graph changes, and ``ready`` once every one is there. Then it stays, idle, until the launcher ends it with
SIGTERM at the launch's end: it destroys its participant and exits.

Why a process: the launcher used to make this participant in its own process and destroy it once
the graph was complete, while the run's processes were still discovering one another. A fresh-clone
CI run (2026-12-25) hung there for good: pytest's main thread in ``rcl_node_fini`` ->
``rmw_fastrtps_shared_cpp::destroy_participant`` -> ``DomainParticipant::set_listener`` (a timed wait
that never ended) while a Fast DDS receive thread of the same participant waited for a mutex in
``on_reader_discovery`` (a 22-vertex wave run; gdb stacks by tests/watchdog.py). Fast DDS has known
deadlocks of this kind in participant destruction. Here the launcher owns no participant, and a probe
that does not end after its SIGTERM is killed (``Launcher._reap_probe``).

Why it is waited for and kept until the launch's end: a probe started beside the nodes made its
participant while a run may already be ticking (the bridge waits for its vertices, camera and
recorder, not for the launcher), and realtime camera runs lost up to 240 ms of frames in a snap, and
a tracked marker with them: 3 of 22 runs with a probe that destroyed its participant once it had
said ``ready`` (2026-12-24), 5 of 50 with one kept idle to the end, against 0 of 36 with the
launcher's own participant. The launcher now waits for ``up`` before it starts the nodes, and ends
the probe with them (its goodbye out of the run): 0 of 50 (2026-12-25). An idle participant costs
nothing to speak of.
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
    """SIGTERM (the launcher's, at the launch's end, or before the graph was complete: a very short
    run, a failed launch) ends it cleanly: its participant destroyed, so that its Fast DDS SHM files
    go with it (SIGTERM's default action left ~25 files a run). SIGINT is ignored: a Ctrl-C at a
    terminal reaches the launcher, which ends the probe itself."""
    want = set(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _exit)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    node = None
    try:
        from .dds_profile import use_profile
        use_profile()
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=['--ros-args', '--disable-rosout-logs', '--log-level', 'error'],
                   signal_handler_options=SignalHandlerOptions.NO)     # SIGTERM: the handler above
        node = rclpy.create_node('oddchain_launcher', enable_rosout=False, start_parameter_services=False)
        print('up', flush=True)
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
        while True:                  # idle until the launch's end (the SIGTERM)
            signal.pause()
    except SystemExit:
        pass
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)     # a second one ends it at once
        from .launcher import end_process
        if 'rclpy' in sys.modules:
            from .take_loop import shut_down_rclpy
            shut_down_rclpy(node)
        end_process()
    return 0


if __name__ == '__main__':
    sys.exit(main())
