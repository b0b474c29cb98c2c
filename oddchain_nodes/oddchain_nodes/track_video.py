"""``oddchain track VIDEO``: the tracker on a video file (lab recording or rendered), no ROS needed.

Reads frames with OpenCV's ``VideoCapture`` (mp4, avi, ... whatever the OpenCV build decodes),
converts them to grey, finds ``--markers N`` markers in the first frame and tracks them
(:class:`core.tracker.MarkerTracker`). Output, one entry per frame, ids stable across frames::

    {"frames": [{"t": seconds, "markers": [{"id": i, "x_px": .., "y_px": .., "x_m": .., "y_m": ..,
                                            "valid": true}]}], "video": .., "calibration": {..}}

Pixels become metres through a calibration: ``--calibration FILE`` (the JSON the camera node
publishes) or ``--metres-per-pixel`` with the image centre as origin (y up).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from .core.camera import Calibration
from .core.tracker import MarkerTracker, TrackerError


class VideoError(ValueError):
    pass


def track_video(path: Path, n_markers: int, metres_per_pixel: float = 1e-3, marker_radius_px: Optional[float] = None,
                calibration: Optional[Calibration] = None, progress=None) -> dict:
    path = Path(path)
    if not path.is_file():
        raise VideoError(f'{path}: no such file')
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
        fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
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


def main_args(args) -> int:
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
        out = track_video(Path(args.video), args.markers, args.metres_per_pixel, args.marker_radius_px, cal, progress)
    except VideoError as exc:
        print(f'oddchain track: {exc}', file=sys.stderr)
        return 1
    if sys.stderr.isatty():
        sys.stderr.write('\n')
    text = json.dumps(out)
    if args.json:
        Path(args.json).write_text(text)
        print(f'{out["n_frames"]} frames, {out["n_markers"]} markers, valid {100 * out["valid_fraction"]:.1f} % '
              f'-> {args.json}')
    else:
        print(text)
    return 0
