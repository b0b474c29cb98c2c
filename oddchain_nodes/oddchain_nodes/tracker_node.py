"""The tracker: camera images -> marker positions in metres and hinge angles, knowing no ground truth.

A thin shell around :class:`core.tracker.MarkerTracker`. Subscribes ``/camera/image_raw`` (the
camera's ``image_qos``: reliable, keep last ``IMAGE_DEPTH`` = 24 frames, 480 ms at 50 fps: the queue
is bounded; a frame the tracker was too slow for is replaced by a newer one and counted as dropped,
from the gaps in the camera's publication sequence numbers) and
``/camera/calibration``; publishes ``/chain/markers`` (``oddchain_msgs/TrackedMarkers``, the image's
stamp) with the hinge angles computed from the tracked positions. It creates that publisher only once
it has the calibration and its image reader has matched the camera's writer (``READY_CHECK_S``): a run's
tick 0 waits for the publisher (the bridge sees it on the graph), so its first frames are not lost
before the link is up. Seen on the graph only, the image link was not always matched at tick 0: a
fresh-clone CI run (2026-12-25) lost the first ~0.4 s of frames of its first camera run.

At exit it writes ``stats_path`` (JSON): frames processed, dropped, processing time and image age
(now - stamp, meaningful in realtime runs) median / p99 / max, split into its three stages from the
DDS sample's timestamps: ``render_ms`` (the camera's publication - the state's stamp: the bridge's
lag plus rendering), ``transport_ms`` (reception - publication; Fast DDS stamps the reception of a
fragmented sample at its first fragment) and ``delivery_ms`` (processing - reception: the rest of
the ~32 fragments of a 2 MB frame, then the wait in the tracker's own queue; ~1 ms for a 480x270
frame). ``delivery_growth_ms`` is how much that part grew over the run, and ``image_age_growth_ms``
how much the whole age grew
along its trend (``core.analysis.robust_growth``: Theil-Sen slope x span, robust to a few late
outliers; the first-vs-last-quarter medians it replaced read 28 ms of "growth" in a CI run that
processed 98 % of the frames) -- the sign of a growing queue -- and the first 50 gaps in the camera's
sequence as (frames processed before, frames missed), to see when frames were lost.

In a recorded run, markers are held while the markers' writer has matched fewer readers than the
run's ``recorders``, and sent in order once it has (``markers_held``): a sample written before its
volatile writer has matched a reader never reaches that reader, as a vertex's torque would not
(``VertexNode.join``). Tick 0 waits for the run's recorder to be ready, which is the reader's side of the
match; the writer's side can come later. A make test of 2026-12-25 lost the first 12 markers
(240 ms) of a recorded camera run that way: 188 of 200 in the file. The hold keeps the last
``HOLD_FRAMES``; ``markers_unsent`` counts those it let go (older ones, or still held at exit: the
recorder never matched), which no reader can have had. A run without a recorder holds nothing: a
reader of one's own that came later would first get a burst of old markers.
Parameters: n_markers, marker_radius_m (5 mm), stats_path, recorders (the run's own: 1 with
``run --record``, else 0).
"""
from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import String

from oddchain_msgs.msg import TrackedMarkers
from sim_bridge.ros_params import declare_number
from sim_bridge.stamps import seconds
from sim_bridge.topic_names import MARKER_TOPIC

from .camera_node import CALIBRATION_TOPIC, IMAGE_TOPIC, calibration_qos, image_qos
from .core.analysis import robust_growth
from .core.camera import Calibration
from .core.tracker import MarkerTracker, TrackerError, hinge_angles
from .image_cdr import parse_mono8
from .node_main import run_node


#: [s] how often the tracker looks whether it can create its markers publisher (calibration in, image
#: reader matched), until it has.
READY_CHECK_S = 0.05
#: Markers held at most while the markers' writer waits for the run's recorders (module doc): 1 s at 50 fps.
HOLD_FRAMES = 50
#: The markers writer's history (reliable, volatile): the held markers go out at once when it matches.
MARKERS_DEPTH = HOLD_FRAMES + 10


class TrackerNode(Node):
    def __init__(self, **node_kwargs) -> None:       # node_kwargs: rclpy Node options (context, overrides)
        super().__init__('tracker', namespace='/camera', **node_kwargs)
        self.n = int(self.declare_parameter('n_markers', 4).value)
        self.marker_radius_m = declare_number(self, 'marker_radius_m', 5.0e-3)
        self.stats_path = self.declare_parameter('stats_path', '').value
        self.recorders = int(self.declare_parameter('recorders', 0).value)
        self.cal = None
        self.tracker = None
        self.processed = 0
        self.dropped = 0
        self.errors = 0
        self._last_seq = None
        self._first_seq = None
        self.gaps: list[tuple[int, int]] = []       # (frames processed before, frames missed)
        self.proc_ms: list[float] = []
        self.age_ms: list[float] = []
        self.render_ms: list[float] = []
        self.transport_ms: list[float] = []
        self.delivery_ms: list[float] = []
        # /chain/markers appears once the calibration is in and the tracker is built: the bridge
        # waits for that publisher before tick 0, so the first frames meet a ready tracker.
        self._pub = None
        self._pub_matched = self.recorders == 0       # nothing to wait for (module doc)
        self._held: deque = deque(maxlen=HOLD_FRAMES)   # markers waiting for the writer's readers to match
        self.markers_held = 0                      # sent late, after the writer matched
        self.markers_unsent = 0                    # let go unsent: beyond HOLD_FRAMES, or held at exit
        self.create_subscription(String, CALIBRATION_TOPIC, self._on_cal, calibration_qos())
        self._img_sub = self.create_subscription(Image, IMAGE_TOPIC, self._on_image, image_qos(), raw=True)
        self._ready_timer = self.create_timer(READY_CHECK_S, self._publish_when_ready)

    def _on_cal(self, msg: String) -> None:
        self.cal = Calibration.from_json(msg.data)
        self.tracker = MarkerTracker(self.n, self.marker_radius_m / self.cal.metres_per_pixel)
        self._publish_when_ready()

    def _publish_when_ready(self, matched: bool = False) -> None:
        """Create the markers publisher once the calibration is in and the image reader has matched
        the camera's writer (``matched``: an image has come, so it has)."""
        if self._pub is None and self.tracker is not None and (matched or self._img_sub.get_publisher_count() >= 1):
            self._pub = self.create_publisher(TrackedMarkers, MARKER_TOPIC, MARKERS_DEPTH)
        if self._pub is not None and self._ready_timer is not None:
            self._ready_timer.cancel()           # (cancelled, not destroyed: this may be its own callback)
            self._ready_timer = None

    def _on_image(self, raw: bytes, info) -> None:
        seq = info.get('publication_sequence_number')
        steps = 1
        if seq:
            if self._last_seq is not None and seq > self._last_seq + 1:
                self.dropped += seq - self._last_seq - 1
                steps = seq - self._last_seq
                self.gaps.append((self.processed, int(steps - 1)))
            self._last_seq = seq
            if self._first_seq is None:
                self._first_seq = seq
        if self.tracker is None:
            self.dropped += 1                       # no calibration yet: cannot map pixels to metres
            return
        if self._pub is None:                       # the first image: the link is up
            self._publish_when_ready(matched=True)
        t0 = time.perf_counter()
        now_ns = time.time_ns()
        sec, nanosec, _enc, frame = parse_mono8(raw)     # serialized Image: no 2 MB conversion
        stamp = Time(sec=sec, nanosec=nanosec)
        try:
            res = self.tracker.update(frame, steps)
        except TrackerError as exc:
            self.errors += 1
            if self.errors == 1:
                self.get_logger().warning(f'{exc} (retrying on the next frames)')
            self.tracker.frames = 0
            return
        xy = self.cal.to_metres(res.px)
        out = TrackedMarkers(stamp=stamp, frame=self.processed)
        out.ids = res.ids.tolist()
        out.x, out.y = xy[:, 0].tolist(), xy[:, 1].tolist()
        out.x_px, out.y_px = res.px[:, 0].tolist(), res.px[:, 1].tolist()
        out.valid = res.valid.tolist()
        out.angles = hinge_angles(xy, res.valid).tolist()
        self._send(out)
        self.processed += 1
        self.proc_ms.append((time.perf_counter() - t0) * 1e3)
        self.age_ms.append((time.time() - seconds(stamp)) * 1e3)
        src, rcv = info.get('source_timestamp') or 0, info.get('received_timestamp') or 0
        if src and rcv:
            self.render_ms.append(src * 1e-6 - seconds(stamp) * 1e3)
            self.transport_ms.append((rcv - src) * 1e-6)
            self.delivery_ms.append((now_ns - rcv) * 1e-6)

    def _send(self, out: TrackedMarkers) -> None:
        """Publish, or hold while the writer has matched fewer readers than the run's recorders (module
        doc); the held go first."""
        if not self._pub_matched:
            self._pub_matched = self._pub.get_subscription_count() >= self.recorders
            if not self._pub_matched:
                self.markers_unsent += len(self._held) == HOLD_FRAMES     # the oldest is let go
                self._held.append(out)
                return
            self.markers_held = len(self._held)
            while self._held:
                self._pub.publish(self._held.popleft())
        self._pub.publish(out)

    def stats(self) -> dict:
        def summary(v):
            a = np.array(v) if v else np.zeros(1)
            return {'median': float(np.median(a)), 'p99': float(np.percentile(a, 99)), 'max': float(a.max())}
        grew = robust_growth(self.age_ms)
        return {'frames_processed': self.processed, 'frames_dropped': self.dropped, 'tracker_errors': self.errors,
                'processing_ms': summary(self.proc_ms), 'image_age_ms': summary(self.age_ms),
                'image_age_growth_ms': grew, 'render_ms': summary(self.render_ms),
                'transport_ms': summary(self.transport_ms), 'delivery_ms': summary(self.delivery_ms),
                'delivery_growth_ms': robust_growth(self.delivery_ms), 'n_markers': self.n, 'first_frame_seq': self._first_seq,
                'markers_held': self.markers_held, 'markers_unsent': self.markers_unsent + len(self._held),
                'gaps': self.gaps[:50]}

    def write_stats(self) -> None:
        if self.stats_path:
            tmp = Path(self.stats_path).with_suffix('.tmp')
            tmp.write_text(json.dumps(self.stats(), indent=1))
            tmp.replace(self.stats_path)


def main(args=None) -> None:
    run_node(TrackerNode, on_exit=lambda n: n.write_stats(), args=args)


if __name__ == '__main__':
    main()
