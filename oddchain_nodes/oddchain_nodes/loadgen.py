"""A load generator with the message pattern of a realtime run, for the recorder's bench and tests.

Per control tick (100 Hz x ``scale``) it publishes, for each of ``n_vertices`` vertices, an
EncoderReading, a VertexAngle and a TorqueCommand, one ChainState, and every other tick one
TrackedMarkers (the camera's 50 fps). The content of every message is a pure function of (kind,
tick, vertex) (:func:`expected`), so a test can check each recorded message against what was sent.

Messages are serialized before the clock starts (rclpy ``publish`` of bytes), so the generator
can reach high rates; above ``ring_ticks`` ticks the serialized ticks are reused cyclically. It
waits until every topic has a subscriber, publishes, and writes ``result_path`` (JSON: published
per topic, achieved rate, wall time) before exiting.

QoS: ``reliable`` (default true: keep last ``depth``, as a lockstep run's topics) or best effort (a
realtime run's). One process sends what the 24 publishing processes of an N = 22 run send (bridge,
22 vertices, tracker), so on one host it gets their 24 default shared-memory segments
(``dds_profile``); with one, a best-effort sender at 10x the load runs out of buffers.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from oddchain_msgs.msg import ChainState, EncoderReading, TorqueCommand, TrackedMarkers, VertexAngle
from oddchain_nodes.dds_profile import RUN_SEGMENT_BYTES, use_profile
from oddchain_nodes.node_main import run_node, wait_for_subscribers
from sim_bridge.ros_params import declare_number
from sim_bridge.topics import MARKER_TOPIC, STATE_TOPIC, angle_topic, encoder_topic, torque_topic

TICK_RATE = 100.0


def topics(n: int) -> dict[str, str]:
    """topic -> type name of the load."""
    out = {}
    for i in range(n):
        out[encoder_topic(i)] = 'oddchain_msgs/msg/EncoderReading'
        out[angle_topic(i)] = 'oddchain_msgs/msg/VertexAngle'
        out[torque_topic(i)] = 'oddchain_msgs/msg/TorqueCommand'
    out[STATE_TOPIC] = 'oddchain_msgs/msg/ChainState'
    out[MARKER_TOPIC] = 'oddchain_msgs/msg/TrackedMarkers'
    return out


def _stamp(tick: int) -> Time:
    ns = tick * 10_000_000
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _angle(tick: int, i: int) -> float:
    return math.pi + 0.2 * math.sin(0.05 * tick + 0.7 * i)


def expected(topic: str, tick: int, n: int):
    """The message the generator publishes on ``topic`` at ``tick`` (pure function)."""
    if topic == STATE_TOPIC:
        m = ChainState(stamp=_stamp(tick), sim_time=tick / TICK_RATE, tick=tick)
        m.x = [0.05 * i + 1e-4 * math.sin(0.01 * tick) for i in range(n)]
        m.y = [1e-3 * math.cos(0.03 * tick + i) for i in range(n)]
        m.vx = [1e-4 * i for i in range(n)]
        m.vy = [-1e-4 * i for i in range(n)]
        m.angles = [_angle(tick, i) for i in range(n)]
        m.torques = [1e-3 * math.sin(0.05 * tick - i) for i in range(n)]
        return m
    if topic == MARKER_TOPIC:
        m = TrackedMarkers(stamp=_stamp(tick), frame=tick // 2)
        m.ids = list(range(n))
        m.x = [0.05 * i for i in range(n)]
        m.y = [1e-3 * math.cos(0.03 * tick + i) for i in range(n)]
        m.x_px = [100.0 + 80.0 * i for i in range(n)]
        m.y_px = [540.0 + 10 * math.cos(0.03 * tick + i) for i in range(n)]
        m.valid = [(tick + i) % 17 != 0 for i in range(n)]
        m.angles = [_angle(tick, i) for i in range(n)]
        return m
    i = int(topic.split('/')[2][1:])
    kind = topic.rsplit('/', 1)[1]
    if kind == 'encoder':
        a = _angle(tick, i)
        counts = int(round(a / (2 * math.pi) * 4096))
        return EncoderReading(stamp=_stamp(tick), tick=tick, vertex=i, raw_counts=counts,
                              angle=counts * 2 * math.pi / 4096)
    if kind == 'angle':
        a = _angle(tick, i)
        return VertexAngle(stamp=_stamp(tick), tick=tick, vertex=i, angle=a, deviation=a - math.pi)
    return TorqueCommand(stamp=_stamp(tick), tick=tick, vertex=i, torque=1e-3 * math.sin(0.05 * tick - i),
                         saturated=(tick + i) % 50 == 0)


def publishes_at(topic: str, tick: int) -> bool:
    return topic != MARKER_TOPIC or tick % 2 == 0


class LoadGen(Node):
    def __init__(self) -> None:
        super().__init__('loadgen', namespace='/bench', start_parameter_services=False)
        self.n = int(self.declare_parameter('n_vertices', 22).value)
        self.scale = declare_number(self, 'scale', 1.0)
        self.duration = declare_number(self, 'duration', 2.0)
        self.ring = int(self.declare_parameter('ring_ticks', 400).value)
        self.result_path = self.declare_parameter('result_path', '').value
        self.wait_s = declare_number(self, 'wait_subscribers_s', 20.0)
        reliable = bool(self.declare_parameter('reliable', True).value)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.declare_parameter('depth', 1000).value),
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
        from oddchain_nodes.recorder_node import msg_class
        self.topics = topics(self.n)
        self.pubs = {t: self.create_publisher(msg_class(ty), t, qos) for t, ty in self.topics.items()}

    def run(self) -> dict:
        n_ticks = int(round(self.duration * TICK_RATE * self.scale))
        ring = min(n_ticks, self.ring)
        order = list(self.topics)
        # Serialize first: the clock measures publishing, not message construction.
        ser = [[(t, serialize_message(expected(t, k, self.n))) for t in order if publishes_at(t, k)]
               for k in range(ring)]
        wait_for_subscribers(list(self.pubs.values()), self.wait_s)
        published = {t: 0 for t in order}
        rate = TICK_RATE * self.scale
        t0 = time.monotonic()
        k = 0
        while k < n_ticks:
            due = min(n_ticks, int((time.monotonic() - t0) * rate) + 1)
            while k < due:
                for t, data in ser[k % ring]:
                    self.pubs[t].publish(data)
                    published[t] += 1
                k += 1
            nxt = t0 + k / rate
            pause = nxt - time.monotonic()
            if pause > 0:
                time.sleep(pause)
        wall = time.monotonic() - t0
        total = sum(published.values())
        out = {'published': published, 'messages': total, 'ticks': n_ticks, 'wall_s': wall,
               'messages_per_s': total / wall if wall > 0 else 0.0, 'target_ticks_per_s': rate,
               'achieved_ticks_per_s': n_ticks / wall if wall > 0 else 0.0, 'ring_ticks': ring,
               'bytes': sum(len(d) for tick in ser for _t, d in tick) * n_ticks / max(ring, 1)}
        time.sleep(0.5)                     # reliable delivery of the tail before the writers go
        if self.result_path:
            Path(self.result_path).write_text(json.dumps(out))
        return out


def main(args=None) -> None:
    use_profile(segment_bytes=RUN_SEGMENT_BYTES)     # one default segment per publishing process of a run
    run_node(LoadGen, body=lambda n: n.run(), args=args)


if __name__ == '__main__':
    main()
