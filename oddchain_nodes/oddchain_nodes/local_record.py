"""Recording of a ``--transport local`` run: the same MCAP layout as a DDS recording, written after
the run from what the run kept, tick by tick (``/chain/state`` and ``/clock``; there are no vertex
messages in a local run). Log and publish times are the simulated time (ns since the run's start),
which the ``oddchain_run`` metadata states as ``time_base: sim``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from oddchain_msgs.msg import ChainState
from sim_bridge.stamps import time_msg
from sim_bridge.topics import STATE_TOPIC

from .core.local_run import RunResult
from .core.mcap_io import McapRecorder, message_definition
from .core.scenario import Scenario
from .recorder_node import find_msg


def record_local(path: Path, scn: Scenario, res: RunResult, metadata: dict) -> dict:
    rec = McapRecorder(path, chunk_seconds=1e9)
    rec.add_metadata('oddchain_run', dict(metadata, transport='local', time_base='sim'))
    for topic, ty in ((STATE_TOPIC, 'oddchain_msgs/msg/ChainState'), ('/clock', 'rosgraph_msgs/msg/Clock')):
        rec.add_topic(topic, ty, message_definition(ty, find_msg))
    r = res.recording
    dt = scn.chain.control_period
    # The run's rows are the states before each tick (t = 0 .. T - dt); the state after the last tick
    # (t = T) is the run's final one, so the file holds ticks 1 .. N as a DDS run's does.
    times, positions, dtheta = list(r.t), list(r.positions), list(r.dtheta)
    if res.final_positions is not None and len(times) == len(r.torques):
        times.append(times[-1] + dt)
        positions.append(res.final_positions)
        dtheta.append(res.final_dtheta)
    for k in range(1, len(times)):
        # The state after tick k-1: positions of tick k, the torques applied during tick k-1.
        t = times[k]
        pos = np.asarray(positions[k])
        vel = (pos - np.asarray(positions[k - 1])) / dt
        m = ChainState(stamp=time_msg(t), sim_time=float(t), tick=k)
        m.x, m.y = pos[:, 0].tolist(), pos[:, 1].tolist()
        m.vx, m.vy = vel[:, 0].tolist(), vel[:, 1].tolist()
        m.angles = (np.asarray(dtheta[k]) + np.where(res.has_hinge, scn.chain.theta0, np.pi)).tolist()
        m.torques = np.asarray(r.torques[k - 1], float).tolist()
        ns = int(round(t * 1e9))
        rec.write(STATE_TOPIC, serialize_message(m), ns, ns, k)
        rec.write('/clock', serialize_message(Clock(clock=time_msg(t))), ns, ns, k)
    return rec.close()
