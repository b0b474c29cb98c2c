"""``oddchain track VIDEO``: the tracker on a video file (lab recording or rendered), no ROS needed.

Reads frames with OpenCV's ``VideoCapture`` (mp4, avi, ... whatever the OpenCV build decodes, and
image sequences named with a printf pattern such as ``frame_%04d.png``, with ``--fps``),
converts them to grey, finds ``--markers N`` markers in the first frame and tracks them
(:class:`core.tracker.MarkerTracker`). Output, one entry per frame, ids stable across frames::

    {"frames": [{"t": seconds, "markers": [{"id": i, "x_px": .., "y_px": .., "x_m": .., "y_m": ..,
                                            "valid": true}]}], "video": .., "calibration": {..}}

Pixels become metres through a calibration: ``--calibration FILE`` (the JSON the camera node
publishes) or ``--metres-per-pixel`` with the image centre as origin (y up).

``--record OUT.mcap`` writes the tracks as a recording that ``oddchain analyze`` reads as it reads an
emulated run's: one ``/chain/markers`` message (``oddchain_msgs/TrackedMarkers``, the tracker node's
type) per frame, stamped with the frame's time, and the ``oddchain_run`` metadata of a scenario
named ``video`` with ``n_vertices`` = the markers, ``arm_length`` the median tracked bond length of
the first frame, and whatever ``--set KEY=VALUE`` gives (the analysis needs the set-up the video
does not show: ``chain_direction``, the ends, ``analysis``); or ``--scenario NAME`` (a shipped
scenario or a YAML file: the set-up the video shows, its parameters and schedule, ``--set`` on top).
The parameters are checked as a scenario's are, before the video is tracked. So a lab video and an emulated run go through the same analysis. Torques are not
in a video: the analysis reports none.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from .core.camera import Calibration
from .core.tracker import MarkerTracker, TrackerError


class VideoError(ValueError):
    pass


def _sequence_start(path: Path) -> bool:
    """Whether ``path`` is a printf pattern (frame_%04d.png) whose frame 0 or 1 exists."""
    if '%' not in path.name:
        return False
    try:
        return any(path.with_name(path.name % k).is_file() for k in (0, 1))
    except (TypeError, ValueError):
        return False


def track_video(path: Path, n_markers: int, metres_per_pixel: float = 1e-3, marker_radius_px: Optional[float] = None,
                calibration: Optional[Calibration] = None, progress=None, fps: Optional[float] = None) -> dict:
    """Track the markers of every frame (module docstring). ``fps``: the camera's frame rate, where the
    file's own is missing or wrong (an image sequence, for which OpenCV assumes 25 fps; a high-speed
    video stored at its playback rate)."""
    path = Path(path)
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise VideoError(f'--fps = {fps} is not allowed: frames per second, > 0')
    if not path.is_file() and not _sequence_start(path):
        raise VideoError(f'{path}: no such file' + (' (nor its frame 0 or 1)' if '%' in path.name else ''))
    if n_markers < 1:
        raise VideoError(f'--markers = {n_markers} is not allowed: >= 1')
    if not metres_per_pixel > 0:
        raise VideoError(f'--metres-per-pixel = {metres_per_pixel} is not allowed: > 0')
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f'{path}: cannot be read as a video (OpenCV VideoCapture could not open it)')
    try:
        ok, frame = cap.read()
        if not ok or frame is None:
            raise VideoError(f'{path}: the video has no frames')
        fps = fps or cap.get(cv2.CAP_PROP_FPS) or 0.0
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        h, w = frame.shape[:2]
        cal = calibration or Calibration(metres_per_pixel, 0.0, 0.0, w, h)
        r = marker_radius_px or 5.0e-3 / cal.metres_per_pixel
        tracker = MarkerTracker(n_markers, r)
        frames = []
        k = 0
        while ok:
            grey = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            # Frame times from the container's frame rate; without one, the decoder's position.
            t = k / fps if fps > 0 else cap.get(cv2.CAP_PROP_POS_MSEC) / 1e3
            if k == 0:
                try:
                    res = tracker.initialise(grey)
                except TrackerError as exc:
                    raise VideoError(f'{path}: first frame: {exc}') from None
            else:
                res = tracker.update(grey)
            xy = cal.to_metres(res.px)
            frames.append({'t': round(t, 9),
                           'markers': [{'id': int(i), 'x_px': float(p[0]), 'y_px': float(p[1]),
                                        'x_m': float(m[0]), 'y_m': float(m[1]), 'valid': bool(v)}
                                       for i, p, m, v in zip(res.ids, res.px, xy, res.valid)]})
            k += 1
            if progress and k % 25 == 0:
                progress(k, total)
            ok, frame = cap.read()
    finally:
        cap.release()
    valid = np.array([[m['valid'] for m in f['markers']] for f in frames])
    return {'video': str(path), 'fps': fps, 'n_frames': len(frames), 'n_markers': n_markers,
            'calibration': json.loads(cal.to_json()), 'marker_radius_px': r,
            'valid_fraction': float(valid.mean()) if valid.size else 0.0, 'frames': frames}


def video_scenario(out: dict, overrides: dict[str, str], base: str = ''):
    """The scenario a video's recording states. With ``base`` (a scenario name or file: the set-up the
    video shows) its parameters and schedule, ``overrides`` applied; it must have as many vertices as
    the video has markers. Without it a scenario ``video``: the markers as vertices, the median bond
    length of the first frame as ``arm_length`` (unless given), then ``overrides``. Checked either way."""
    import dataclasses

    from .core.scenario import ParameterError, build, load
    if base:
        scn = load(base, overrides)
        if scn.chain.n_vertices != out['n_markers']:
            raise ParameterError(f'--scenario {base} has n_vertices = {scn.chain.n_vertices}, but the video is '
                                 f'tracked with --markers {out["n_markers"]}: they must be equal')
        return dataclasses.replace(scn, description=f'markers tracked in {out["video"]}, set-up of scenario '
                                   f'{scn.name}', source=out['video'])
    params: dict = {'n_vertices': out['n_markers']}
    first = np.array([[m['x_m'], m['y_m']] for m in out['frames'][0]['markers']]) if out.get('frames') else None
    if first is not None and out['n_markers'] > 1:
        params['arm_length'] = round(float(np.median(np.linalg.norm(np.diff(first, axis=0), axis=1))), 5)
    params.update(overrides)
    return build('video', f'markers tracked in {out["video"]}', params, [], source=out['video'])


def write_recording(out: dict, path: Path, overrides: dict[str, str], base: str = '') -> dict:
    """The tracks of :func:`track_video` as an MCAP recording (module docstring); its summary."""
    from rclpy.serialization import serialize_message

    from oddchain_msgs.msg import TrackedMarkers
    from sim_bridge.stamps import time_msg

    from .core.mcap_io import McapRecorder, message_definition
    from sim_bridge.topic_names import MARKER_TOPIC
    from .core.tracker import hinge_angles
    from .dds_run import run_metadata
    from .recorder_node import find_msg
    scn = video_scenario(out, overrides, base)
    rec = McapRecorder(path, chunk_seconds=1e9)
    meta = run_metadata(scn, overrides, 'video')
    rec.add_metadata('oddchain_run', dict(meta, transport='video', time_base='video', video=out['video'],
                                          fps=out['fps'], valid_fraction=out['valid_fraction'],
                                          calibration=out['calibration']))
    ty = 'oddchain_msgs/msg/TrackedMarkers'
    rec.add_topic(MARKER_TOPIC, ty, message_definition(ty, find_msg))
    for k, f in enumerate(out['frames']):
        ms = f['markers']
        xy = np.array([[m['x_m'], m['y_m']] for m in ms])
        valid = np.array([m['valid'] for m in ms], bool)
        msg = TrackedMarkers(stamp=time_msg(f['t']), frame=k)
        msg.ids = [m['id'] for m in ms]
        msg.x, msg.y = xy[:, 0].tolist(), xy[:, 1].tolist()
        msg.x_px, msg.y_px = [m['x_px'] for m in ms], [m['y_px'] for m in ms]
        msg.valid = valid.tolist()
        msg.angles = hinge_angles(xy, valid).tolist()
        ns = int(round(f['t'] * 1e9))
        rec.write(MARKER_TOPIC, serialize_message(msg), ns, ns, k)
    return rec.close()


def main_args(args) -> int:
    from .core.scenario import ParameterError, parse_set
    if (args.set or args.scenario) and not args.record:
        print('oddchain track: --set and --scenario describe the set-up for --record; give --record OUT.mcap too',
              file=sys.stderr)
        return 2
    try:
        overrides = parse_set(args.set or [])
        if args.record:             # a bad set-up is refused before the video is tracked
            video_scenario({'n_markers': max(args.markers, 1), 'video': args.video}, overrides, args.scenario or '')
    except ParameterError as exc:
        print(f'oddchain track: {exc}', file=sys.stderr)
        return 1
    cal = None
    if args.calibration:
        try:
            cal = Calibration.from_json(Path(args.calibration).read_text())
        except (OSError, ValueError, TypeError) as exc:
            print(f'oddchain track: --calibration {args.calibration}: {exc}', file=sys.stderr)
            return 1

    def progress(done, total):
        if sys.stderr.isatty():
            sys.stderr.write(f'\r  tracked {done}/{total or "?"} frames')
            sys.stderr.flush()
    try:
        out = track_video(Path(args.video), args.markers, args.metres_per_pixel, args.marker_radius_px, cal, progress,
                          args.fps)
    except VideoError as exc:
        print(f'oddchain track: {exc}', file=sys.stderr)
        return 1
    if sys.stderr.isatty():
        sys.stderr.write('\n')
    line = f'{out["n_frames"]} frames, {out["n_markers"]} markers, valid {100 * out["valid_fraction"]:.1f} %'
    if args.json:
        Path(args.json).write_text(json.dumps(out))
        print(f'{line} -> {args.json}')
    if args.record:
        try:
            summary = write_recording(out, Path(args.record), overrides, args.scenario or '')
        except ParameterError as exc:           # one that needs the tracked arm_length to show
            print(f'oddchain track: {exc}', file=sys.stderr)
            return 1
        print(f'{line} -> {args.record} ({summary.get("messages", out["n_frames"])} messages; '
              f'oddchain analyze {args.record})')
    if not args.json and not args.record:
        print(json.dumps(out))
    return 0
