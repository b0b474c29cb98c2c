"""The camera: renders what the lab's overhead camera would see, from the bridge's ground truth.

A thin shell around :mod:`core.camera`. Subscribes ``/chain/state``; whenever the state's time
reaches the next frame time (1/fps apart: 50 fps at the default), renders a mono8 frame and
publishes it on ``/camera/image_raw`` (``sensor_msgs/Image``, header stamp = the state's stamp).
The calibration (metres per pixel, the table point at the image centre, size) is published once on
``/camera/calibration`` (``std_msgs/String``, JSON, transient local so late subscribers get it).
The image centre is put on the chain's centre in the first state unless ``origin_x``/``origin_y``
are given.

QoS of images: reliable, keep last ``IMAGE_DEPTH`` (24 frames, 480 ms at 50 fps): a subscriber that
falls further behind loses the oldest frames instead of queueing them (the tracker counts the
frames it missed from the sequence numbers and reports how old the images it processed were);
reliable because a 2 MB frame travels in many fragments, and best effort loses the whole frame with
any one of them (measured, realtime truss with recorder on 2 cores: best effort depth 1 lost 105 of
180 frames; reliable depth 1 lost 72; depth 4 with the fast serializer below lost 1 to 30 from run
to run; depth 8 lost 2 in each of 3 runs -- the whole emulation shares two cores and delivers in
bursts). The depth is how long the tracker may be kept off the CPU without losing a frame: it
needs ~1.5 ms of the 20 ms between frames, so it catches up at once. Depth 8 (160 ms) lost 26 of
200 frames once in a slow ``make test`` (2026-12-23); a tracker stopped (SIGSTOP) for 0.3 s in a
realtime truss (8 s, 400 frames) lost 7 at depth 8 and 0 (twice) at 24, for 0.6 s 20 at depth 8
and 0 and 1 at 24 -- and once 30 in one gap, with images up to 1.2 s old (most likely the camera
held by the stopped reader's SHM port lock, which a sender gives up after
``dds_profile.SHM_LOCK_TIMEOUT_S``, whatever the depth; not traced). The 24 frames (48 MB) fit the
camera's segment (``IMAGE_SEGMENT_BYTES``, 32 frames).

SHM segment: Fast DDS sends a 2 MB frame as ~32 fragments, each held in the *writer's* shared-memory
segment until the reader has taken it. The default 512 KiB segment holds a quarter of one frame
(presumably the camera then waits on the tracker fragment by fragment): a frame reached the tracker
33-67 ms (median; p99 150-210 ms) after its first fragment (realtime truss with camera, 2-core VM,
the tracker's ``delivery_ms``), although the tracker needs ~1 ms a frame and a 480x270 frame took
~1 ms. The camera therefore runs with a profile (``dds_profile.use_profile``) whose segment holds
``IMAGE_SEGMENT_BYTES`` (64 MiB, 32 frames; pages are only allocated as they are used): median image
age 46-58 -> 11-25 ms, p99 180-200 -> 63-150 ms over 7 runs (24 MiB: 17-20 ms, p99 up to 330 ms).
Parameters: width, height, fps, metres_per_pixel, origin_x, origin_y (NaN = auto), noise, blur_px,
gradient, marker_radius_m, seed.
"""
from __future__ import annotations

import math

from typing import Optional

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import String

from oddchain_msgs.msg import ChainState
from sim_bridge.ros_params import declare_number
from sim_bridge.topics import STATE_TOPIC, state_qos

from .core.camera import Calibration, CameraModel, Renderer
from .dds_profile import IMAGE_SEGMENT_BYTES, use_profile
from .node_main import run_node
from .image_cdr import serialize_mono8

IMAGE_TOPIC = '/camera/image_raw'
CALIBRATION_TOPIC = '/camera/calibration'
IMAGE_DEPTH = 24         # frames a subscriber may fall behind (480 ms at 50 fps) before frames are dropped


def image_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=IMAGE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def calibration_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class CameraNode(Node):
    def __init__(self) -> None:
        super().__init__('camera', namespace='/camera')
        d = self.declare_parameter
        def num(name, default):
            return declare_number(self, name, default)
        self.width, self.height = int(d('width', 1920).value), int(d('height', 1080).value)
        self.fps = num('fps', 50.0)
        self.mpp = num('metres_per_pixel', 1.0e-3)
        self.origin = (num('origin_x', math.nan), num('origin_y', math.nan))
        self.model_kw = dict(fps=self.fps, noise=num('noise', 2.0), blur_px=num('blur_px', 0.8),
                             gradient=num('gradient', 0.2),
                             marker_radius_m=num('marker_radius_m', 5.0e-3), seed=int(d('seed', 0).value))
        self.renderer = None
        self.next_t = 0.0
        self.frames = 0
        self._img_pub = self.create_publisher(Image, IMAGE_TOPIC, image_qos())
        self._cal_pub = self.create_publisher(String, CALIBRATION_TOPIC, calibration_qos())
        self.create_subscription(ChainState, STATE_TOPIC, self._on_state, state_qos())
        if not any(math.isnan(v) for v in self.origin):
            # Known origin (the launcher passes the chain's initial centre): build the renderer and
            # publish the calibration now, not at the first state, where the set-up (noise bank)
            # would stall a realtime stream and the frames queued behind it would be dropped.
            self._setup(None)

    def _setup(self, pos: Optional[np.ndarray]) -> None:
        ox, oy = self.origin
        centre = pos.mean(axis=0) if pos is not None else (ox, oy)
        cal = Calibration(self.mpp, centre[0] if math.isnan(ox) else ox, centre[1] if math.isnan(oy) else oy,
                          self.width, self.height)
        self.renderer = Renderer(CameraModel(calibration=cal, **self.model_kw))
        self._cal_pub.publish(String(data=cal.to_json()))
        self.get_logger().info(f'calibration: {cal.to_json()}')

    def _on_state(self, msg: ChainState) -> None:
        if msg.sim_time + 1e-9 < self.next_t:
            return
        pos = np.column_stack([msg.x, msg.y])
        if self.renderer is None:
            self._setup(pos)
        self.next_t = msg.sim_time + 1.0 / self.fps if self.next_t == 0.0 else self.next_t + 1.0 / self.fps
        frame = self.renderer.render(pos)
        # Serialized by hand (the same message as rclpy's serializer writes, 15x faster for 2 Mpx).
        self._img_pub.publish(serialize_mono8(msg.stamp.sec, msg.stamp.nanosec, 'camera', frame))
        self.frames += 1


def main(args=None) -> None:
    use_profile(segment_bytes=IMAGE_SEGMENT_BYTES, with_run=True)
    run_node(CameraNode, args=args)


if __name__ == '__main__':
    main()
