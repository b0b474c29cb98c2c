"""The video pipeline over real DDS: bridge -> camera (50 fps images) -> tracker -> /chain/markers."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import oddchain
from oddchain_nodes.core.mcap_io import read_recording

pytestmark = pytest.mark.integration


def test_realtime_run_with_camera_tracker_keeps_up_and_matches_ground_truth(tmp_path):
    rec = tmp_path / 'video.mcap'
    r = oddchain('run', 'truss', '--clock', 'realtime', '--duration', '4', '--set', 'camera=true',
                 '--json', '--record', str(rec))
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    trk = run['tracker']
    seen = trk['frames_processed'] + trk['frames_dropped']
    assert seen >= 150                                        # 4 s at 50 fps, less start-up
    # keeps up; the drops are counted. The message names when they were lost (the gaps), which
    # pytest's shortened repr of the whole dict leaves out.
    assert trk['frames_processed'] >= 0.9 * seen, json.dumps({k: trk[k] for k in (
        'frames_processed', 'frames_dropped', 'gaps', 'first_frame_seq', 'image_age_ms', 'processing_ms')})
    assert trk['image_age_growth_ms'] < 20.0, trk             # no growing queue
    got = read_recording(rec)
    states = {(m.stamp.sec, m.stamp.nanosec): m for _r, m in got.decoded('/chain/state')}
    errs, valid = [], []
    for _r, mk in got.decoded('/chain/markers'):
        st = states[(mk.stamp.sec, mk.stamp.nanosec)]        # a frame carries its state's stamp
        valid.append(all(mk.valid))
        errs.append(np.hypot(np.array(mk.x) - st.x, np.array(mk.y) - st.y))
    # a shortfall says where it was: gaps the recorder saw ('lost', 'before_first') or a missing tail
    assert len(errs) == trk['frames_processed'], json.dumps(
        {'recorded': len(errs), 'recording': run['recording']['topics'].get('/chain/markers'),
         'last_marker_stamp': [mk.stamp.sec + mk.stamp.nanosec * 1e-9 for _r, mk in got.decoded('/chain/markers')][-1:],
         'last_state_stamp': max((s[0] + s[1] * 1e-9 for s in states), default=None),
         **{k: trk[k] for k in ('frames_processed', 'frames_dropped', 'gaps', 'first_frame_seq',
                                   'markers_held', 'markers_unsent')}})
    assert all(valid)
    assert np.median(np.concatenate(errs)) < 0.8e-3           # the lab's 0.8 mm resolution
    # The same recording analysed from the markers alone finds the same snapping.
    a = oddchain('analyze', str(rec), '--json', '--source', 'markers')
    assert a.returncode == 0, a.stderr
    res = json.loads(a.stdout)
    assert res['source'].startswith('tracked markers') and res['snapping'] is True
    s = json.loads(oddchain('analyze', str(rec), '--json').stdout)
    # 2 s analysis window: FFT bins 0.5 Hz apart (~30 % of 1.7 Hz), refined by a parabola; 10 %.
    assert res['snap_frequency_hz'] == pytest.approx(s['snap_frequency_hz'], rel=0.1)
    # the frames are on the run's clock (their states' sim time), as the states are: the same window,
    # to a frame (20 ms) and a tick (10 ms). It is cut in time and missing frames are filled: cut by
    # count, frames dropped before it moved it late (CI, 2026-12-22: 2.05 s against 2.01 s).
    assert res['analysis_window_s'] == pytest.approx(s['analysis_window_s'], abs=0.03)


def test_the_tracker_holds_its_markers_until_its_writer_has_matched_a_reader(context):
    """A sample written before its volatile writer has matched a reader never reaches that reader: the
    12 first markers of a recorded camera run were lost so (make test, 2026-12-25). The tracker holds
    them, the last HOLD_FRAMES, and sends them in order once its writer has matched the run's recorder
    (a run without one holds nothing)."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from oddchain_msgs.msg import TrackedMarkers
    from oddchain_nodes import tracker_node
    from sim_bridge.topic_names import MARKER_TOPIC

    node = tracker_node.TrackerNode(context=context, parameter_overrides=[Parameter('recorders', value=1)])
    reader = rclpy.create_node('markers_reader', context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    ex.add_node(reader)
    try:
        node._pub = node.create_publisher(TrackedMarkers, MARKER_TOPIC, tracker_node.MARKERS_DEPTH)
        n_early = tracker_node.HOLD_FRAMES + 3
        for i in range(n_early):                       # no reader yet: held, the 3 oldest let go
            node._send(TrackedMarkers(frame=i))
        assert node.stats()['markers_unsent'] == 3 + tracker_node.HOLD_FRAMES
        got = []
        reader.create_subscription(TrackedMarkers, MARKER_TOPIC, lambda m: got.append(m.frame),
                                   tracker_node.MARKERS_DEPTH)
        deadline = time.monotonic() + 10
        while node._pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert node._pub.get_subscription_count() == 1
        node._send(TrackedMarkers(frame=n_early))          # matched: the held go first, then this one
        deadline = time.monotonic() + 10
        while len(got) < tracker_node.HOLD_FRAMES + 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert got == list(range(3, n_early + 1))
        st = node.stats()
        assert st['markers_held'] == tracker_node.HOLD_FRAMES and st['markers_unsent'] == 3
    finally:
        ex.shutdown()
        reader.destroy_node()
        node.destroy_node()
    unrecorded = tracker_node.TrackerNode(context=context)       # no recorder: sent at once, no reader or not
    try:
        unrecorded._pub = unrecorded.create_publisher(TrackedMarkers, MARKER_TOPIC, tracker_node.MARKERS_DEPTH)
        unrecorded._send(TrackedMarkers(frame=0))
        st = unrecorded.stats()
        assert not unrecorded._held and st['markers_held'] == 0 and st['markers_unsent'] == 0
    finally:
        unrecorded.destroy_node()
