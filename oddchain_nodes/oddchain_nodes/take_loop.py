"""The control loop's own wait set: the hot subscriptions of a node taken without an executor.

rclpy's executors rebuild their wait set from every entity of every node (subscriptions, timers,
the six parameter services, guard conditions) in Python at each ``spin_once``, then dispatch through
generators and tasks: ~0.1-0.3 ms per wake-up. A vertex wakes three times per tick (its encoder
reading and two neighbours' angles), the bridge once per torque, so on two cores the executor was
what bounded the lockstep tick rate (issue 7).

:class:`TakeLoop` waits on one rcl wait set that holds

* the hot subscriptions: every queued message is taken in a tight loop (``take_message``) and
  handed to the subscription's own callback, in arrival order per subscription;
* the node's services (parameter services, the bridge's kick service): when one is ready the
  loop hands over to the node's executor for one ``spin_once(0)``, which serves it (and whatever else
  is ready) through the usual callbacks;
* rclpy's signal guard condition: Ctrl-C / SIGTERM end the loop with ``ExternalShutdownException``,
  as ``rclpy.spin`` would.

Timers and clients are not in the wait set: a node that needs them (the bridge's parameter pushes)
spins its executor for them itself. When the executor runs it may also take hot messages; both
paths call the same callback.

A signal guard condition (the loop's, an executor's) is never destroyed while rclpy's signal
handlers are installed: :func:`keep_to_the_end`. rclpy's signal thread (rclpy 9.1.2,
``signal_handler.cpp``) walks its list of registered guard conditions and triggers each, with no
lock against their unregistering and destruction on the main thread. A loop closed at once on the
SIGINT that woke it, as the bridge and the vertices did, could be destroyed under that walk: the
thread then died in ``rcl_trigger_guard_condition`` / ``rcl_guard_condition_get_options`` (SIGSEGV;
measured: 2 of 40 such processes, and 5 of 10 with 300 other guard conditions registered; two such
crashes in dmesg on 2026-12-24, and a realtime bridge that wrote no result after a Ctrl-C in a CI
run that day). A process of ours ends rclpy with :func:`shut_down_rclpy`, which uninstalls the
handlers first (that joins the thread) and then shuts rclpy down: ``rclpy.try_shutdown()`` alone
destroys the global executor's signal guard condition (``rclpy.spin``'s, a command's
``spin_once``'s) before it uninstalls them. What is kept goes with the process after that.
"""
from __future__ import annotations

from contextlib import ExitStack

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition


#: Objects that hold a signal guard condition, left alive until the process ends (:func:`keep_to_the_end`).
_KEPT: list = []


def keep_to_the_end(owner) -> None:
    """Keep ``owner`` (a closed :class:`TakeLoop`'s guard condition, an executor) from being destroyed
    until the process ends, so that its signal guard condition stays registered while rclpy's signal
    thread may still walk the list (this module's note)."""
    _KEPT.append(owner)


def kept_executor(node):
    """A SingleThreadedExecutor with ``node`` added, kept to the end (:func:`keep_to_the_end`): the
    bridge's and the vertices'."""
    executor = SingleThreadedExecutor()
    keep_to_the_end(executor)
    executor.add_node(node)
    return executor


def shut_down_rclpy(*nodes) -> None:
    """Destroy ``nodes`` (None: skipped), then ``rclpy.try_shutdown()`` of the default context,
    rclpy's signal handlers uninstalled first (this module's note); a signal that comes after is the
    default action's (SIGTERM ends the process). All under :func:`launcher.teardown_limit` (the last
    node's destruction destroys the DDS participant): not to be called inside another such block."""
    import rclpy
    from rclpy.signals import uninstall_signal_handlers

    from .launcher import teardown_limit
    with teardown_limit():
        for node in nodes:
            if node is not None:
                node.destroy_node()
        uninstall_signal_handlers()
        rclpy.try_shutdown()


class TakeLoop:
    def __init__(self, node, executor, hot: list) -> None:
        self.node, self.executor = node, executor
        self._hot = list(hot)
        self._services = list(node.services)
        self._sigint = SignalHandlerGuardCondition(context=node.context)
        self._stack = ExitStack()
        for sub in self._hot:
            self._stack.enter_context(sub.handle)
        for srv in self._services:
            self._stack.enter_context(srv.handle)
        self._stack.enter_context(self._sigint.handle)
        self._stack.enter_context(node.context.handle)
        self._ws = _rclpy.WaitSet(len(self._hot), 1, 0, 0, len(self._services), 0, node.context.handle)
        self._by_pointer = {sub.handle.pointer: (sub.handle.take_message, sub.msg_type, sub.raw, sub.callback)
                            for sub in self._hot}
        self.wakeups = 0
        self.taken = 0

    def spin_once(self, timeout_s: float) -> int:
        """Wait at most ``timeout_s`` (< 0: forever) for work; take it all; return messages taken."""
        ws = self._ws
        ws.clear_entities()
        for sub in self._hot:
            ws.add_subscription(sub.handle)
        for srv in self._services:
            ws.add_service(srv.handle)
        ws.add_guard_condition(self._sigint.handle)
        ws.wait(-1 if timeout_s < 0 else int(timeout_s * 1e9))
        self.wakeups += 1
        if ws.get_ready_entities('guard_condition') or not self.node.context.ok():
            raise ExternalShutdownException()
        n = 0
        for ptr in ws.get_ready_entities('subscription'):
            take, mtype, raw, cb = self._by_pointer[ptr]
            while True:
                got = take(mtype, raw)
                if got is None:
                    break
                cb(got[0])
                n += 1
        if ws.get_ready_entities('service'):
            self.executor.spin_once(timeout_sec=0.0)
        self.taken += n
        return n

    def close(self) -> None:
        """Release the handles; the signal guard condition stays registered (:func:`keep_to_the_end`)."""
        self._stack.close()
        keep_to_the_end(self._sigint)
