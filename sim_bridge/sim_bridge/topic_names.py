"""Topic and service names of the emulated chain, in one place: no ROS imported, so that the pure
core (recording analysis) and the command line's parser use the same names as the nodes.
``sim_bridge.topics`` gives them with the QoS profiles. The camera's image and calibration topics are
in camera_node, beside their QoS.
"""
from __future__ import annotations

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
#: The tracker's markers (oddchain_msgs/TrackedMarkers): the lab's video pipeline, recorded.
MARKER_TOPIC = f'{NAMESPACE}/markers'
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
#: The chain drawn for RViz2 / Foxglove (visualization_msgs/MarkerArray: ``oddchain viz``, ``render
#: OUT.mcap``), by default in RViz2's default fixed frame and at a rate RViz2 and Foxglove draw smoothly.
VIZ_TOPIC = f'{NAMESPACE}/visualization'
VIZ_FRAME = 'map'
VIZ_RATE_HZ = 30.0
#: Where a recording's chain positions are read from (``analyze`` and ``render --source``): the state
#: topic, the markers topic, or ``auto`` (the markers where the recording has them).
POSITION_SOURCES = ('auto', 'state', 'markers')
