"""Camera renderer and marker tracker on synthetic frames with known positions (no ROS)."""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from conftest import oddchain
from oddchain_nodes.core.camera import Calibration, CameraModel, Renderer
from oddchain_nodes.core.tracker import MarkerTracker, TrackerError, hinge_angles

MEDIAN_PX = 0.1          # issue 4: median position error below 0.1 px ...
MEDIAN_MM = 0.8          # ... and below 0.8 mm at the default scale


def _chain(n, t, amp=0.08):
    s = np.arange(n) * 0.075
    y = amp * np.sin(np.pi * s / s[-1]) * np.cos(2 * np.pi * 0.7 * t) + 0.003 * np.sin(7 * t + s)
    return np.column_stack([s - s.mean(), y])


def _errors(results, truth):
    return np.concatenate([np.linalg.norm(r.px - tp, axis=1)[r.valid] for r, tp in zip(results, truth)])


def _swaps(results, truth):
    return sum(int(np.any(np.argmin(np.linalg.norm(r.px[:, None] - tp[None], axis=2), axis=1)[r.valid]
                          != r.ids[r.valid])) for r, tp in zip(results, truth))


def _track(frames):
    tr = MarkerTracker(N, CameraModel().marker_radius_px)
    return [tr.initialise(frames[0])] + [tr.update(f) for f in frames[1:]]


N = 12


def test_noisy_blurred_frames_subpixel_and_no_swaps():
    model = CameraModel(noise=3.0, blur_px=1.0, gradient=0.3, seed=4)
    ren = Renderer(model)
    pos = [_chain(N, k / 50) for k in range(120)]
    frames = [ren.render(p) for p in pos]
    truth = [model.calibration.to_pixels(p) for p in pos]
    res = _track(frames)
    err = _errors(res, truth)
    assert all(r.valid.all() for r in res)
    assert np.median(err) < MEDIAN_PX
    assert np.median(err) * model.calibration.metres_per_pixel < MEDIAN_MM * 1e-3
    assert _swaps(res, truth) == 0


def test_rendered_marker_centroid_is_its_true_centre():
    """No noise, no blur: the renderer's anti-aliasing keeps the centroid at the centre."""
    model = CameraModel(noise=0.0, blur_px=0.0, gradient=0.0)
    ren = Renderer(model)
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(20):
        p = _chain(N, 0.0) + rng.uniform(-1e-3, 1e-3, size=(N, 2))
        tr = MarkerTracker(N, model.marker_radius_px)
        r = tr.initialise(ren.render(p))
        errs.append(np.linalg.norm(r.px - model.calibration.to_pixels(p), axis=1))
    assert np.max(errs) < 0.03          # measured: median 0.009 px, max 0.024 px


def test_two_touching_markers_keep_their_identities():
    """Vertices 5 and 6 approach until their markers touch, then part again."""
    model = CameraModel(body_radius_m=4e-3, seed=2)      # small bodies, so the markers can meet
    ren = Renderer(model)
    r_m = model.marker_radius_m
    pos, truth = [], []
    for k in range(81):
        p = _chain(N, 0.0, amp=0.0)
        gap = 0.075 - (0.075 - 2 * r_m) * math.sin(math.pi * k / 80)      # 75 mm -> 10 mm (touching) -> 75
        p[6:, 0] -= (0.075 - gap)
        pos.append(p)
        truth.append(model.calibration.to_pixels(p))
    res = _track([ren.render(p) for p in pos])
    assert _swaps(res, truth) == 0
    closest = int(np.argmin([abs(t[6, 0] - t[5, 0]) for t in truth]))       # the scene: they do touch
    assert abs(truth[closest][6, 0] - truth[closest][5, 0]) <= 2 * model.marker_radius_px + 1e-6
    err = _errors(res, truth)
    assert np.median(err) < MEDIAN_PX


def test_occluded_marker_is_invalid_then_recovered():
    model = CameraModel(seed=3)
    ren = Renderer(model)
    pos = [_chain(N, k / 50) for k in range(60)]
    hidden = range(20, 26)
    frames = [ren.render(p, occluders_m=((p[4, 0], p[4, 1], 16e-3),) if k in hidden else ())
              for k, p in enumerate(pos)]
    truth = [model.calibration.to_pixels(p) for p in pos]
    res = _track(frames)
    for k, r in enumerate(res):
        assert r.valid[4] == (k not in hidden), k
        assert np.delete(r.valid, 4).all()
    assert _swaps(res, truth) == 0
    assert np.median(_errors(res, truth)) < MEDIAN_PX
    assert np.linalg.norm(res[30].px[4] - truth[30][4]) < MEDIAN_PX * 5


def test_marker_leaving_the_frame_is_reported_invalid_not_invented():
    model = CameraModel(calibration=Calibration(width=640, height=360), seed=5)
    ren = Renderer(model)
    pos, truth = [], []
    for k in range(60):
        p = _chain(6, 0.0, amp=0.02) + np.array([0.004 * k, 0.0])     # drifts right, 4 px per frame
        pos.append(p)
        truth.append(model.calibration.to_pixels(p))
    tr = MarkerTracker(6, model.marker_radius_px)
    res = [tr.initialise(ren.render(pos[0]))] + [tr.update(ren.render(p)) for p in pos[1:]]
    last = res[-1]
    inside = truth[-1][:, 0] < 640 - 15
    assert not last.valid[~inside].any() and last.valid[inside].all()
    assert _swaps(res, truth) == 0
    assert np.median(_errors(res, truth)) < MEDIAN_PX


def test_first_frame_without_markers_is_a_clear_error():
    blank = np.full((360, 640), 80, np.uint8)
    with pytest.raises(TrackerError, match='found 0 markers in the first frame, expected 3'):
        MarkerTracker(3, 5.0).initialise(blank)


def test_hinge_angles_from_positions():
    xy = np.array([[0, 0], [1, 0], [1 + math.cos(0.3), math.sin(0.3)], [2, 1]], float)
    th = hinge_angles(xy, np.ones(4, bool))
    assert th[0] == th[-1] == math.pi and th[1] == pytest.approx(math.pi + 0.3)
    assert np.isnan(hinge_angles(xy, np.array([True, True, False, True]))[1:3]).all()


def test_mono8_cdr_matches_rclpy_serializer():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image
    from oddchain_nodes.image_cdr import serialize_mono8
    f = (np.arange(33 * 7) % 251).astype(np.uint8).reshape(33, 7)
    m = Image(height=33, width=7, encoding='mono8', step=7, data=f.tobytes())
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 12, 345, 'camera'
    from rclpy.serialization import deserialize_message
    ours = serialize_mono8(12, 345, 'camera', f)
    assert len(ours) == len(serialize_message(m))
    back = deserialize_message(ours, Image)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (12, 345, 'camera')
    assert (back.height, back.width, back.encoding, back.step, back.is_bigendian) == (33, 7, 'mono8', 7, 0)
    assert bytes(back.data) == f.tobytes()


@pytest.mark.parametrize('frame_id', ['camera', 'cam', ''])
def test_mono8_cdr_parser_reads_rclpy_and_our_messages(frame_id):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image
    from oddchain_nodes.image_cdr import parse_mono8, serialize_mono8
    f = (np.arange(33 * 7) % 251).astype(np.uint8).reshape(33, 7)
    m = Image(height=33, width=7, encoding='mono8', step=7, data=f.tobytes())
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 12, 345, frame_id
    for raw in (serialize_message(m), serialize_mono8(12, 345, frame_id, f)):
        sec, nanosec, enc, px = parse_mono8(raw)
        assert (sec, nanosec, enc) == (12, 345, 'mono8')
        assert np.array_equal(px, f)


def test_track_cli_on_a_lossless_video(tmp_path):
    model = CameraModel(seed=6)
    ren = Renderer(model)
    path = tmp_path / 'chain.avi'
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'FFV1'), 50, (1920, 1080), False)
    pos = [_chain(N, k / 50) for k in range(40)]
    for p in pos:
        w.write(ren.render(p))
    w.release()
    out = tmp_path / 'tracks.json'
    r = oddchain('track', str(path), '--markers', str(N), '--json', str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert len(data['frames']) == 40
    assert data['frames'][1]['t'] == pytest.approx(0.02)
    errs = []
    for f, p in zip(data['frames'], pos):
        assert [m['id'] for m in f['markers']] == list(range(N))
        px = np.array([[m['x_px'], m['y_px']] for m in f['markers']])
        truth = model.calibration.to_pixels(p)
        assert (np.argmin(np.linalg.norm(px[:, None] - truth[None], axis=2), axis=1) == np.arange(N)).all()
        errs.append(np.linalg.norm(px - truth, axis=1))
        xm = np.array([[m['x_m'], m['y_m']] for m in f['markers']])
        assert np.median(np.linalg.norm(xm - p, axis=1)) < MEDIAN_MM * 1e-3     # image centre = table origin
    assert np.median(errs) < MEDIAN_PX


def test_track_cli_on_an_image_sequence_with_its_frame_rate(tmp_path):
    """A printf pattern reads an image sequence; --fps gives its frame rate (OpenCV assumes 25)."""
    ren = Renderer(CameraModel(seed=7))
    for k in range(6):
        cv2.imwrite(str(tmp_path / f'frame_{k:04d}.png'), ren.render(_chain(4, k / 50)))
    r = oddchain('track', str(tmp_path / 'frame_%04d.png'), '--markers', '4', '--fps', '50')
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data['fps'] == 50 and [f['t'] for f in data['frames']] == pytest.approx([k / 50 for k in range(6)])
    assert all(m['valid'] for f in data['frames'] for m in f['markers'])
    r = oddchain('track', str(tmp_path / 'none_%04d.png'), '--markers', '4')
    assert r.returncode == 1 and 'no such file (nor its frame 0 or 1)' in r.stderr

@pytest.mark.parametrize('kind', ['garbage', 'blank', 'missing'])
def test_track_cli_bad_videos(tmp_path, kind):
    path = tmp_path / 'v.avi'
    if kind == 'garbage':
        path.write_bytes(b'not a video at all')
        expect = 'cannot be read as a video'
    elif kind == 'blank':
        w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'FFV1'), 50, (320, 240), False)
        for _ in range(3):
            w.write(np.full((240, 320), 80, np.uint8))
        w.release()
        expect = 'found 0 markers in the first frame'
    else:
        expect = 'no such file'
    r = oddchain('track', str(path), '--markers', '3')
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0], r.stderr


def test_long_gap_during_fast_motion_is_recovered_at_once():
    """A tracker that missed 16 frames (a stalled process) finds every marker in the next one."""
    model = CameraModel(seed=7)
    ren = Renderer(model)
    pos = [_chain(N, k / 50, amp=0.15) for k in range(60)]
    truth = [model.calibration.to_pixels(p) for p in pos]
    tr = MarkerTracker(N, model.marker_radius_px)
    tr.initialise(ren.render(pos[0]))
    for p in pos[1:20]:
        tr.update(ren.render(p))
    after = tr.update(ren.render(pos[37]), steps=17)
    moved = np.max(np.linalg.norm(truth[37] - truth[19], axis=1))
    assert moved > 3 * (model.marker_radius_px + tr.gate)          # far outside any local window
    assert after.valid.all()
    assert np.median(np.linalg.norm(after.px - truth[37], axis=1)) < MEDIAN_PX
    assert _swaps([after], [truth[37]]) == 0
