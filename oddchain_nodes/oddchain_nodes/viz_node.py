"""The chain as ``visualization_msgs/MarkerArray`` on ``/chain/visualization``, for RViz2 and Foxglove.

A thin shell around ``core.chain_markers``: it takes the newest ``/chain/state`` (best effort, keep
last 1: it never holds the bridge back, in lockstep or realtime) and, at most ``rate`` times a
second of wall-clock time, publishes the markers of the newest state it has not drawn yet, stamped
with that state's stamp, in the frame ``frame_id`` (default ``map``, RViz2's default fixed frame:
the table plane, no TF needed). The run's scene (tau_max for the colour scale, the ground line,
obstacles, which vertices drive a motor) comes from the run's metadata, latched on
``/oddchain/run_info`` by the bridge (and by ``replay``). The node draws nothing until it has come
(once discovery has matched the two, up to ~3 s here), so that no frame shows a wrong scene; a run that
never publishes it (not one of ours) is drawn with the default scene (no ground, every vertex a
motor) from SCENE_WAIT_S after its first state. The markers are
published reliable, keep last 1, volatile: what RViz2's MarkerArray display asks for by default.

``oddchain viz`` builds it in the command's process (``live.viz``), from a second terminal on the
run's ROS_DOMAIN_ID, for a run or a replay.
"""
from __future__ import annotations

import json
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sim_bridge.topics import NAMESPACE, RUN_INFO_TOPIC, STATE_TOPIC, VIZ_FRAME, VIZ_RATE_HZ, VIZ_TOPIC, latched_qos

from .core.chain_markers import Scene, chain_markers, scene_from_metadata

#: How long the node waits for the run's metadata after the first state before it draws with the
#: default scene [s].
SCENE_WAIT_S = 5.0


def marker_array(markers: list[dict], stamp, frame_id: str):
    """``visualization_msgs/MarkerArray`` of the dicts of ``chain_markers``."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray
    out = MarkerArray()
    for d in markers:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action, m.text = d['ns'], d['id'], d['type'], d['action'], d['text']
        for k, v in d['pose']['position'].items():
            setattr(m.pose.position, k, v)
        for k, v in d['pose']['orientation'].items():
            setattr(m.pose.orientation, k, v)
        m.scale.x, m.scale.y, m.scale.z = d['scale']['x'], d['scale']['y'], d['scale']['z']
        m.color = ColorRGBA(**d['color'])
        m.points = [Point(**p) for p in d['points']]
        m.colors = [ColorRGBA(**c) for c in d['colors']]
        out.markers.append(m)
    return out


class VizNode(Node):
    def __init__(self, name: str = 'viz', namespace: str = NAMESPACE, parameter_overrides=None) -> None:
        super().__init__(name, namespace=namespace, start_parameter_services=False,
                         parameter_overrides=parameter_overrides or [])
        from oddchain_msgs.msg import ChainState
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray
        rate = float(self.declare_parameter('rate', VIZ_RATE_HZ).value)
        if not 0 < rate <= 1000:
            raise ValueError(f'rate = {rate!r} is not allowed: must be in (0, 1000] Hz')
        self.frame_id = str(self.declare_parameter('frame_id', VIZ_FRAME).value)
        if not self.frame_id:
            raise ValueError('frame_id = "" is not allowed: RViz2 and Foxglove need a frame to draw in')
        self.scene, self.have_scene = Scene(), False
        self.newest, self.first_state = None, None
        self.published = 0
        self.pub = self.create_publisher(MarkerArray, VIZ_TOPIC, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE))
        self.create_subscription(ChainState, STATE_TOPIC, self._state, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE))
        self.create_subscription(String, RUN_INFO_TOPIC, self._run_info, latched_qos())
        self.create_timer(1.0 / rate, self._draw)

    def _state(self, msg) -> None:
        self.newest = msg
        if self.first_state is None:
            self.first_state = time.monotonic()

    def _run_info(self, msg) -> None:
        if not self.have_scene:
            self.scene, self.have_scene = scene_from_metadata(json.loads(msg.data)), True

    def _draw(self) -> None:
        if self.newest is None or (not self.have_scene and time.monotonic() - self.first_state < SCENE_WAIT_S):
            return
        s, self.newest = self.newest, None
        markers = chain_markers(s.x, s.y, s.torques, self.scene, sim_time=s.sim_time, tick=s.tick)
        self.pub.publish(marker_array(markers, s.stamp, self.frame_id))
        self.published += 1


def add_markers(recording, out, rate: float = VIZ_RATE_HZ, frame_id: str = VIZ_FRAME,
                progress=None) -> dict:
    """``oddchain render RECORDING.mcap OUT.mcap``: a copy of ``recording`` with the viz node's
    markers added on ``/chain/visualization``, for Foxglove (open OUT.mcap, a 3D panel in frame
    ``frame_id``) or a replay into RViz2. Every record of the recording is copied (messages, with
    their log and publish times; schemas; metadata, its recorder's stats kept); the markers are drawn
    from its ``/chain/state`` (positions and torques; the scene from its metadata), one state per
    1/``rate`` s of simulated time, logged at that state's log time. A recording without states (a
    tracked video) is refused: its markers are the chain already."""
    import math
    from pathlib import Path

    from rclpy.serialization import serialize_message

    from builtin_interfaces.msg import Time

    from .core.mcap_io import McapRecorder, RecordingError, message_definition, read_recording
    from .recorder_node import find_msg
    recording, out = Path(recording), Path(out)
    if not (math.isfinite(rate) and 0 < rate <= 1000):
        raise ValueError(f'--fps = {rate} is not allowed: markers per second of simulated time, in (0, 1000]')
    if out.resolve() == recording.resolve():
        raise ValueError(f'OUT = {out} is not allowed: it is the recording itself (write a new file)')
    contents = read_recording(recording)
    if STATE_TOPIC not in contents.topics:
        raise RecordingError(f'{recording}: no {STATE_TOPIC} to draw (a tracked recording: its markers are '
                             'the chain; render it to a video instead)')
    if VIZ_TOPIC in contents.topics:
        raise RecordingError(f'{recording}: already has {VIZ_TOPIC}')
    scene = scene_from_metadata(contents.run_metadata())
    rec = McapRecorder(out, chunk_seconds=1e9, fsync=False)
    for name, data in contents.metadata.items():
        if name != 'oddchain_recording':
            rec.add_metadata(name, data)
    for topic, type_name in contents.topics.items():
        rec.add_topic(topic, type_name, contents.schemas.get(type_name, ''))
    marker_type = 'visualization_msgs/msg/MarkerArray'
    rec.add_topic(VIZ_TOPIC, marker_type, message_definition(marker_type, find_msg))
    states = sum(1 for m in contents.messages if m.topic == STATE_TOPIC)
    drawn, seen, next_t = 0, 0, -math.inf
    for m in contents.messages:
        rec.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns, m.sequence)
        if m.topic != STATE_TOPIC:
            continue
        seen += 1
        s = contents.decode(m)
        if s.sim_time + 1e-9 < next_t:
            continue
        next_t = (math.floor(s.sim_time * rate + 1e-6) + 1) / rate   # the first state at or after each k / rate
        markers = chain_markers(s.x, s.y, s.torques, scene, sim_time=s.sim_time, tick=s.tick)
        arr = marker_array(markers, Time(sec=int(s.stamp.sec), nanosec=int(s.stamp.nanosec)), frame_id)
        rec.write(VIZ_TOPIC, serialize_message(arr), m.log_time_ns, m.publish_time_ns, drawn)
        drawn += 1
        if progress:
            progress(seen, states)
    stats = contents.recording_stats()
    stats['visualization'] = {'topic': VIZ_TOPIC, 'marker_arrays': drawn, 'rate_hz': rate, 'frame_id': frame_id,
                              'from': str(recording), 'scene_from_metadata': bool(contents.run_metadata())}
    rec.close(extra=stats)
    return {'recording': str(recording), 'output': str(out), 'marker_arrays': drawn, 'states': states,
            'rate_hz': rate, 'frame_id': frame_id, 'topic': VIZ_TOPIC, 'bytes': out.stat().st_size}
