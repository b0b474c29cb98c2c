"""``oddchain replay``: republish a recording over DDS with its original timing (or scaled).

Reads the recording with :func:`core.mcap_io.read_recording` (a truncated file replays up to where
it breaks), creates one publisher per recorded topic with the recorded message type, and publishes
the serialized bytes unchanged (rclpy ``publish`` of bytes: no decode, no re-encode). Message k is
sent at wall time start + (log_time_k - log_time_first) / rate.

* ``--topics``: only these topics; ``--start S``: skip the first S seconds of the recording;
* ``--loop``: start again at the end (until Ctrl-C); ``--rate R``: R times the recorded speed;
* ``--wait S``: before the first message, wait (at most S s) until every replayed topic has a
  matched subscriber;
* ``--clock``: publish ``/clock`` at ``clock_hz`` with the recording's time (its log time), so that
  nodes with ``use_sim_time`` (e.g. the tracker) follow the replay; a recorded ``/clock`` is then
  not republished.

* The recording's run metadata goes out latched on ``/oddchain/run_info`` (with ``replayed_from``),
  as the bridge of a live run sends it, so that ``oddchain record`` of a replay says what it holds.

Transport: on one host, the shared-memory segments of a whole run (``dds_profile.use_profile``,
as the load generator's), since one process sends what all of them sent.
QoS: reliable, keep last REPLAY_DEPTH, volatile (what the recorder and the analysis tools subscribe
with). A reliable writer drops its oldest sample that a reader has not acknowledged yet once its
history is full, so the depth is the recorder's (1000 samples, 5 s of a topic at 2x): a reader that
stalls for a moment on a loaded machine still gets every message. At the end the replay waits (at most
ACK_TIMEOUT_S) until the subscribers have acknowledged every message before it exits, and names the
topics where they did not (``unacknowledged_topics`` in ``--json``).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Optional

from .core.mcap_io import RecordingContents, read_recording

#: History depth of the replay's writers [samples]: the recorder's reader depth (recorder_node ``depth``).
REPLAY_DEPTH = 1000
#: At the end, how long to wait for the subscribers to acknowledge the last messages [s].
ACK_TIMEOUT_S = 10.0


def plan(contents: RecordingContents, topics: Optional[list[str]], start: float, clock: bool):
    """The messages to send, in order, with their offsets [s] from the first one sent."""
    unknown = sorted(set(topics or []) - set(contents.topics))
    if unknown:
        raise ValueError(f'--topics: {", ".join(unknown)} not in the recording (it has: '
                         f'{", ".join(sorted(contents.topics))})')
    keep = set(topics) if topics else set(contents.topics)
    if clock:
        keep.discard('/clock')
    if not contents.messages:
        return []
    t_first = contents.messages[0].log_time_ns
    t_start = t_first + int(start * 1e9)
    msgs = [m for m in contents.messages if m.topic in keep and m.log_time_ns >= t_start]
    return [((m.log_time_ns - t_start) * 1e-9, m) for m in msgs]


def _publish_run_info(node, contents: RecordingContents, path: Path, rate: float):
    """The recording's ``oddchain_run`` metadata, latched, as a live run's bridge publishes it."""
    import json

    from std_msgs.msg import String

    from sim_bridge.topics import RUN_INFO_TOPIC, latched_qos
    meta = contents.run_metadata()
    if not meta:
        return None
    pub = node.create_publisher(String, RUN_INFO_TOPIC, latched_qos())
    pub.publish(String(data=json.dumps({**meta, 'replayed_from': str(path), 'replay_rate': rate}, default=str)))
    return pub


def replay(path: Path, rate: float = 1.0, loop: bool = False, topics: Optional[list[str]] = None,
           start: float = 0.0, clock: bool = False, clock_hz: float = 100.0, wait: float = 1.0,
           say: Callable[[str], None] | None = None) -> dict:
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from sim_bridge.stamps import time_msg

    from .node_main import wait_for_acks, wait_for_subscribers
    from .recorder_node import msg_class
    from .take_loop import shut_down_rclpy
    if not rate > 0:
        raise ValueError(f'--rate = {rate} is not allowed: > 0')
    if start < 0:
        raise ValueError(f'--start = {start} is not allowed: >= 0')
    say = say or (lambda s: print(s, file=sys.stderr, flush=True))
    contents = read_recording(path, topics=set(topics) if topics else None)
    if not contents.complete:
        say(f'oddchain replay: warning: {contents.recovered_line()}')
    schedule = plan(contents, topics, start, clock)
    if not schedule:
        raise ValueError(f'{path}: nothing to replay (no messages after --start {start} s on the chosen topics)')
    used = sorted({m.topic for _o, m in schedule})
    # One process sends what a whole run's processes sent: their shared-memory segments (and the
    # camera's, for recorded images), or a reader a moment late makes the segment run out, samples
    # are lost and repaired at the next heartbeat, seconds later and out of order (measured: 6 of 8
    # replays at 2x on a loaded 2-core machine recorded every topic out of order; none with this).
    from .dds_profile import IMAGE_SEGMENT_BYTES, RUN_SEGMENT_BYTES, use_profile
    images = any(contents.topics[t] == 'sensor_msgs/msg/Image' for t in used)
    use_profile(segment_bytes=RUN_SEGMENT_BYTES + (IMAGE_SEGMENT_BYTES if images else 0))
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'])
    sent = 0
    unacked: list[str] = []
    t_wall0 = time.monotonic()
    try:
        node = rclpy.create_node('replay', namespace='/oddchain', start_parameter_services=False)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPLAY_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        pubs = {t: node.create_publisher(msg_class(contents.topics[t]), t, qos) for t in used}
        clock_pub = node.create_publisher(Clock, '/clock', qos) if clock else None
        _publish_run_info(node, contents, path, rate)     # the node keeps the writer (latched) to the end
        t_rec0 = schedule[0][1].log_time_ns * 1e-9 - schedule[0][0]
        waiting = wait_for_subscribers(list(pubs.values()) + ([clock_pub] if clock_pub else []), wait)
        if waiting:
            say(f'oddchain replay: no subscriber after {wait:g} s on {waiting} of the replayed topics; starting anyway')
        span = schedule[-1][0]
        say(f'oddchain replay: {len(schedule)} messages on {len(used)} topics, {span:.2f} s of recording '
            f'at {rate:g}x' + (' (looping; Ctrl-C stops)' if loop else ''))
        while True:
            t0 = time.monotonic()
            next_clock = 0.0
            for offset, m in schedule:
                due = t0 + offset / rate
                while True:
                    now = time.monotonic()
                    rec_now = (now - t0) * rate
                    if clock_pub is not None and rec_now >= next_clock:
                        clock_pub.publish(Clock(clock=time_msg(t_rec0 + next_clock)))
                        next_clock += 1.0 / clock_hz
                        continue
                    if now >= due:
                        break
                    wake = due if clock_pub is None else min(due, t0 + next_clock / rate)
                    time.sleep(max(0.0, wake - now))
                pubs[m.topic].publish(m.data)
                sent += 1
            if not loop:
                break
        # Reliable delivery of the tail: a writer's samples die with its process, so wait until every
        # matched reader has acknowledged them (a fixed 0.3 s lost 100 of 200 states on a loaded VM).
        unacked = wait_for_acks([p for _t, p in sorted(pubs.items())] + ([clock_pub] if clock_pub else []),
                                ACK_TIMEOUT_S)
        if unacked:
            say(f'oddchain replay: warning: after {ACK_TIMEOUT_S:g} s, not every subscriber has acknowledged '
                f'the last messages on {", ".join(unacked)}')
    except KeyboardInterrupt:
        say('oddchain replay: interrupted')
    finally:
        shut_down_rclpy()                  # its signal handlers first: take_loop's note
    wall = time.monotonic() - t_wall0
    return {'recording': str(path), 'messages_sent': sent, 'topics': len(used),
            'recording_span_s': schedule[-1][0], 'rate': rate, 'wall_time_s': wall, 'unacknowledged_topics': unacked}
