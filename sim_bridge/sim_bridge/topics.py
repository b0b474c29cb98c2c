"""QoS profiles of the emulated chain, with its topic names (defined in ``topic_names``, which needs
no ROS, and given here too), in one place.

Control loop QoS (why):
* lockstep: RELIABLE, KEEP_LAST 50, VOLATILE. A lost encoder reading or torque would stall a tick
  until its timeout, so delivery must be guaranteed; depth covers bursts when a process is slow.
* realtime: BEST_EFFORT, KEEP_LAST 1, VOLATILE. A control loop wants the newest sample, never a
  retransmitted stale one: a late angle is worth less than none (the vertex then uses the last one).
* state and clock: RELIABLE, KEEP_LAST 10, for recorders and analysis tools.
* events (kicks and live parameter changes from outside): RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1000.
* the recorder's progress (how far a recorded lockstep run may run ahead): BEST_EFFORT, KEEP_LAST 1.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .topic_names import (EVENTS_TOPIC, KICK_SERVICE, MARKER_TOPIC, NAMESPACE, POSITION_SOURCES,
                          RECORDER_LEAVING_TOPIC, RECORDER_PROGRESS_TOPIC, RECORDER_READY_TOPIC,
                          RUN_INFO_TOPIC, RUN_RECORDER_NODE, STATE_TOPIC, VIZ_FRAME, VIZ_RATE_HZ, VIZ_TOPIC,
                          angle_topic, encoder_topic, torque_topic, vertex_name)

__all__ = ['EVENTS_TOPIC', 'KICK_SERVICE', 'MARKER_TOPIC', 'NAMESPACE', 'POSITION_SOURCES',
           'RECORDER_LEAVING_TOPIC', 'RECORDER_PROGRESS_TOPIC', 'RECORDER_READY_TOPIC', 'RUN_INFO_TOPIC',
           'RUN_RECORDER_NODE', 'STATE_TOPIC', 'VIZ_FRAME', 'VIZ_RATE_HZ', 'VIZ_TOPIC', 'angle_topic',
           'encoder_topic', 'torque_topic', 'vertex_name', 'control_qos', 'events_qos', 'latched_qos',
           'leaving_qos', 'progress_qos', 'state_qos']


def control_qos(clock: str) -> QoSProfile:
    if clock == 'realtime':
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def state_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def events_qos() -> QoSProfile:
    """Reliable, transient local, depth 1000: rare messages that must not be lost; a reliable late
    subscriber with transient local durability gets every change made so far."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def progress_qos() -> QoSProfile:
    """Reliable, keep last 10: only the newest word of each recorder counts, and the next comes 20 ms
    later. The 10 are every recorder's together (a keyless topic has one history), so a reader that
    takes nothing for a while keeps only the last 10 words of any recorder: a word that must arrive
    has its own topic (``leaving_qos``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def leaving_qos() -> QoSProfile:
    """Reliable, keep all: every recorder's one leaving word stays in the bridge's reader until it is
    taken, however long the bridge is held up. Depth 10 on the progress topic lost it: a bridge held
    up 1.5 s (SIGSTOP) while one recorder left and another went on lost the word in 2 of 3 runs, and
    took the one that left for killed (test_live; CI 2026-12-22 and 2026-12-24, where a send held the
    bridge during a recorder's stop)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1: a late subscriber still gets the one message."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
