"""QoS profiles and topic names of the emulated chain, in one place.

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

NAMESPACE = '/chain'


def vertex_name(i: int) -> str:
    return f'v{i:02d}'


def encoder_topic(i: int) -> str:
    return f'{NAMESPACE}/{vertex_name(i)}/encoder'


def angle_topic(i: int) -> str:
    return f'{NAMESPACE}/{vertex_name(i)}/angle'


def torque_topic(i: int) -> str:
    return f'{NAMESPACE}/{vertex_name(i)}/torque'


STATE_TOPIC = f'{NAMESPACE}/state'
#: The recorder says here (std_msgs/Empty, latched) that every topic it was given has matched a
#: publisher; a bridge with wait_for_recorder holds tick 0 until then. Outside the recorded prefixes.
RECORDER_READY_TOPIC = '/oddchain/recorder_ready'
#: The run's own recorder node (``run --record``): a bridge with wait_for_recorder waits for it by this
#: name from tick 0 on, before its first progress message.
RUN_RECORDER_NODE = '/chain/recorder'
#: Every recorder of ours (the run's own, ``run --record``, and one that joins, ``oddchain record``)
#: says here (oddchain_msgs/RecorderProgress: its name, the tick of the last state it has taken)
#: about 50 times a second; a lockstep bridge keeps within ``recorder_pace.RECORDER_LAG_TICKS`` of
#: the slowest. Outside the recorded prefixes.
RECORDER_PROGRESS_TOPIC = '/oddchain/recorder_progress'
#: A recorder says here once, as it stops, that it leaves (the same message: its name and last tick);
#: the bridge no longer waits for it. Why a topic of its own: ``leaving_qos``.
RECORDER_LEAVING_TOPIC = '/oddchain/recorder_leaving'
KICK_SERVICE = f'{NAMESPACE}/kick'
#: The changes made to a run from outside (kicks, the bridge's parameters set live), as the bridge
#: applied them (oddchain_msgs/RunEvent): recorded, so that a recording's analysis knows of them.
EVENTS_TOPIC = f'{NAMESPACE}/events'
#: What the run is (std_msgs/String, latched: the JSON of ``dds_run.run_metadata``: scenario, every
#: parameter, schedule, clock, git revision, command), so that a recorder started later
#: (``oddchain record``) can say in its file what it recorded. Outside the recorded prefixes.
RUN_INFO_TOPIC = '/oddchain/run_info'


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
