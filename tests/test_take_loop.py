"""The take loop (oddchain_nodes/take_loop.py) closed at once on the SIGINT that woke it, as the bridge
and the vertices close theirs: the process must not crash in rclpy's signal thread."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.integration

#: A node with 300 other signal guard conditions registered before its loop's (rclpy's signal thread
#: takes longer to walk the list: 5 of 10 such processes crashed when close() destroyed the loop's
#: guard condition, 2 of 40 with none), busy in Python when the SIGINT comes.
CLOSED_ON_SIGINT = """
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerGuardCondition
from oddchain_nodes.take_loop import TakeLoop
rclpy.init()
node = rclpy.create_node('closed_on_sigint')
executor = SingleThreadedExecutor()
executor.add_node(node)
others = [SignalHandlerGuardCondition(node.context) for _ in range(300)]
loop = TakeLoop(node, executor, [])
print('ready', flush=True)
try:
    while True:
        sum(range(1000))
except KeyboardInterrupt:
    loop.close()
print('closed', flush=True)
rclpy.try_shutdown()
"""


def test_a_take_loop_closed_on_the_sigint_that_stopped_it_does_not_crash_rclpys_signal_thread():
    ends = []
    for _ in range(8):
        p = subprocess.Popen([sys.executable, '-c', CLOSED_ON_SIGINT], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        try:
            assert p.stdout.readline().strip() == 'ready', p.stderr.read()
            time.sleep(0.05)
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        ends.append((p.returncode, out.strip(), err[-1500:]))
    assert all(rc == 0 and out == 'closed' for rc, out, _err in ends), ends
