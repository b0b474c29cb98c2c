"""``oddchain render RECORDING.mcap OUT.avi``: a recording filmed as the lab films its chain, no ROS needed.

Why: to look at a run rather than read it, and to put an emulated run through the lab's own video
pipeline (``oddchain track`` -> ``oddchain analyze``), frame for frame as the lab camera would see it.

How the pieces fit:

* the recording's trajectory (``recording_analysis.trajectory``: the ground truth ``/chain/state``
  where recorded, else the tracked markers) is sampled at the camera's frame times k / ``fps``
  (the recorded sample nearest each, from the first sample to the last);
* each frame is drawn by the camera node's own renderer (``core.camera.Renderer``: table with its
  light gradient, arms, vertex bodies, one white marker per vertex, blur, sensor noise);
* the frame is centred on everything the chain sweeps through (to the millimetre) unless
  ``--origin`` says otherwise, and holds it with 5 cm around (``--size auto``, in multiples of 16
  px; ``--size 1920x1080`` is the lab camera's frame, ~0.9 MB a frame in FFV1 with the sensor
  noise, which no codec compresses); the calibration is written beside the video (``OUT.calibration.json``, the
  JSON the camera node publishes), so that ``oddchain track OUT.avi --calibration
  OUT.calibration.json`` maps pixels back to the same metres;
* written with OpenCV's ``VideoWriter``: FFV1 (lossless, ``.avi`` or ``.mkv``) by default, what the
  tracker should be given; ``--codec mjpg`` or ``mp4v`` for a smaller file to watch (lossy: the
  markers' centroids move by compression).

Errors (a recording without a trajectory, a bad size, a codec OpenCV cannot write here) are one
line naming the argument and the allowed values; exit 1. Progress on stderr when it is a terminal.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Optional

from sim_bridge.topic_names import POSITION_SOURCES

if TYPE_CHECKING:        # numpy is imported where it is used: the command line's parser loads this module
    import numpy as np

#: Codecs offered (FourCC) and the containers they are written to.
CODECS = {'ffv1': 'FFV1', 'mjpg': 'MJPG', 'mp4v': 'mp4v'}
#: With ``--size auto``, the frame holds every recorded position with this much table around it [m].
VIEW_MARGIN_M = 0.05


class RenderError(ValueError):
    """Bad input or a video that cannot be written: one line for the user, exit 1."""


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """The recorded sample nearest each frame time k / fps (a camera running on the run's clock) from
    the first sample to the last."""
    import numpy as np
    t = np.asarray(t, float)
    if t.size == 0:
        return np.zeros(0, int)
    k0, k1 = math.ceil(t[0] * fps - 1e-6), math.floor(t[-1] * fps + 1e-6)
    times = np.arange(k0, k1 + 1) / fps
    idx = np.clip(np.searchsorted(t, times), 0, t.size - 1)
    before = np.clip(idx - 1, 0, t.size - 1)
    nearer = np.abs(t[before] - times) <= np.abs(t[idx] - times)
    return np.where(nearer, before, idx)


def render(recording: Path, out: Path, fps: float = 50.0, metres_per_pixel: float = 1e-3,
           size: Optional[tuple[int, int]] = None, origin: Optional[tuple[float, float]] = None,
           noise: float = 2.0, blur_px: float = 0.8, seed: int = 0, codec: str = 'ffv1', source: str = 'auto',
           progress: Optional[Callable[[int, int], None]] = None) -> dict:
    """Render ``recording`` to the video ``out`` (module docstring); returns what was written."""
    import cv2
    import numpy as np

    from .core.camera import Calibration, CameraModel, Renderer
    from .core.mcap_io import read_recording
    from .core.recording_analysis import trajectory
    if not (math.isfinite(fps) and fps > 0):
        raise RenderError(f'--fps = {fps} is not allowed: frames per second, > 0')
    for name, v, ok in (('--metres-per-pixel', metres_per_pixel, metres_per_pixel > 0), ('--noise', noise, noise >= 0),
                        ('--blur', blur_px, blur_px >= 0)):
        if not (math.isfinite(v) and ok):
            raise RenderError(f'{name} = {v} is not allowed: {"> 0" if name == "--metres-per-pixel" else ">= 0"}')
    if codec not in CODECS:
        raise RenderError(f'--codec = {codec!r} is not allowed: one of {", ".join(CODECS)}')
    if out.suffix.lower() not in ('.avi', '.mkv', '.mp4', '.mov'):
        raise RenderError(f'OUT = {out} is not allowed: a video (.avi, .mkv, .mp4 or .mov), or a .mcap for the chain drawn for Foxglove / RViz2')
    contents = read_recording(recording)
    tr = trajectory(contents, source)
    if len(tr.t) == 0:
        raise RenderError(f'{recording}: no trajectory to render')
    lo, hi = np.nanmin(tr.positions, axis=(0, 1)), np.nanmax(tr.positions, axis=(0, 1))
    if origin is None:                 # the centre of all the chain's positions, to the millimetre
        origin = (round(float(lo[0] + hi[0]) / 2, 3) + 0.0, round(float(lo[1] + hi[1]) / 2, 3) + 0.0)   # no -0.0
    if size is None:                   # what the chain sweeps through, with a margin all round
        span = 2 * np.maximum(np.abs(hi - origin), np.abs(np.asarray(origin) - lo)) + 2 * VIEW_MARGIN_M
        size = tuple(int(max(64, 16 * math.ceil(v / metres_per_pixel / 16))) for v in span)
    if not all(16 <= v <= 16384 for v in size):
        raise RenderError(f'--size = {size[0]}x{size[1]} is not allowed: 16 to 16384 pixels each way')
    cal = Calibration(metres_per_pixel, float(origin[0]), float(origin[1]), int(size[0]), int(size[1]))
    model = CameraModel(calibration=cal, fps=fps, noise=noise, blur_px=blur_px, seed=seed)
    frames = frame_indices(tr.t, fps)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*CODECS[codec]), fps, (cal.width, cal.height), False)
    if not writer.isOpened():
        raise RenderError(f'--codec {codec}: OpenCV cannot write {out.suffix} files with it here '
                          '(try --codec ffv1 with .avi)')
    ren = Renderer(model)
    px = cal.to_pixels(tr.positions[frames])
    outside = int(np.sum(np.any((px < 0) | (px > (cal.width - 1, cal.height - 1)), axis=(1, 2))))
    try:
        for n, k in enumerate(frames):
            pos = tr.positions[k]
            # The trajectory interpolates a marker the tracker lost for a while; one it never found is
            # NaN: not drawn, and its vertex put at the others' centre so the arms stay in the frame.
            seen = np.all(np.isfinite(pos), axis=1)
            if not seen.all():
                pos = np.where(seen[:, None], pos, np.nanmean(pos[seen], axis=0) if seen.any() else 0.0)
            writer.write(ren.render(pos, markers=seen))
            if progress:
                progress(n + 1, len(frames))
    finally:
        writer.release()
    cal_path = out.with_suffix('.calibration.json')
    cal_path.write_text(cal.to_json())
    return {'video': str(out), 'calibration': str(cal_path), 'frames': int(len(frames)), 'fps': fps,
            'codec': codec, 'source': tr.source, 'n_markers': int(tr.positions.shape[1]),
            'first_frame_t_s': float(tr.t[frames[0]]) if len(frames) else 0.0, 'duration_s': float(len(frames) / fps), 'frames_leaving_the_view': outside,
            'calibration_values': json.loads(cal.to_json()), 'bytes': out.stat().st_size}


def add_parser(sub) -> None:
    rn = sub.add_parser('render', help='film a recording as the lab camera would (a video for looking or for track), '
                        'or add the chain drawn for Foxglove / RViz2 (OUT.mcap)',
                        description='Render a recording (its /chain/state, else its tracked markers) to a video, '
                        'frame by frame as the camera node draws it (markers, arms, bodies, light gradient, blur, '
                        'noise), with its calibration beside it (OUT.calibration.json): `oddchain track OUT '
                        '--markers N --calibration OUT.calibration.json` reads it back. With OUT.mcap instead: a copy '
                        'of the recording with the chain drawn for Foxglove / RViz2 (what oddchain viz draws live; '
                        'the video options do not apply).')
    rn.add_argument('recording', help='an MCAP recording (oddchain run --record, or track --record)')
    rn.add_argument('out', help='the video to write (.avi or .mkv for ffv1; .avi/.mp4 for mjpg/mp4v), or a .mcap: '
                    'a copy of the recording with the chain drawn as visualization_msgs/MarkerArray on '
                    '/chain/visualization, for Foxglove or RViz2 (oddchain viz offline)')
    rn.add_argument('--fps', type=float, default=None, help='frames per second (default 50, the lab camera); for a '
                    '.mcap, marker arrays per simulated second (default 30)')
    rn.add_argument('--frame', default='map', metavar='ID', help="for a .mcap: the markers' frame id (default 'map')")
    rn.add_argument('--metres-per-pixel', type=float, default=1e-3, help='scale [m/px] (default 1e-3)')
    rn.add_argument('--size', default='auto', metavar='WxH', help='frame size in pixels, e.g. 1920x1080 (the lab '
                    "camera's); default auto: every recorded position with 5 cm around it, in multiples of 16 px")
    rn.add_argument('--origin', metavar='X,Y', help='table point at the image centre [m] (default: the centre of '
                    'every recorded position, to the mm)')
    rn.add_argument('--noise', type=float, default=2.0, help='sensor noise sigma [grey levels] (default 2)')
    rn.add_argument('--blur', type=float, default=0.8, help='Gaussian blur sigma [px] (default 0.8)')
    rn.add_argument('--seed', type=int, default=0, help='seed of the sensor noise (default 0)')
    rn.add_argument('--codec', choices=sorted(CODECS), default='ffv1',
                    help='ffv1: lossless (default; for track); mjpg, mp4v: smaller, lossy (for watching)')
    rn.add_argument('--source', choices=POSITION_SOURCES, default='auto',
                    help='which trajectory of the recording (default auto: the state where recorded)')
    rn.add_argument('--json', action='store_true', help='print one JSON object with what was written')
    rn.set_defaults(func=main_args)


def _pair(text: str, sep: str, what: str, kind: type):
    parts = text.split(sep)
    try:
        if len(parts) != 2:
            raise ValueError
        return kind(parts[0]), kind(parts[1])
    except ValueError:
        raise RenderError(f'{what} = {text!r} is not allowed: two numbers separated by {sep!r}') from None


def _progress(every: int, did: str, what: str):
    """A progress line on stderr when it is a terminal: every ``every`` items and at the last."""
    def show(done, total):
        if sys.stderr.isatty() and (done % every == 0 or done == total):
            sys.stderr.write(f'\r  {did} {done}/{total} {what}')
            if done == total:
                sys.stderr.write('\n')
            sys.stderr.flush()
    return show


def _main_markers(args) -> int:
    """``render RECORDING.mcap OUT.mcap``: the recording with the chain drawn for Foxglove / RViz2."""
    from .core.mcap_io import RecordingError
    from .viz_node import add_markers

    fps = 30.0 if args.fps is None else args.fps
    try:
        out = add_markers(Path(args.recording), Path(args.out), fps, args.frame, _progress(500, 'drew from', 'states'))
    except (RecordingError, ValueError, OSError) as exc:
        print(f'oddchain render: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{out["marker_arrays"]} marker arrays ({out["rate_hz"]:g} per simulated second, frame '
              f'{out["frame_id"]!r}) on {out["topic"]} -> {out["output"]} ({out["bytes"] / 1e6:.1f} MB, with every '
              f'record of {out["recording"]})')
        print(f'  open it in Foxglove (a 3D panel, display frame {out["frame_id"]!r}), or replay it into RViz2: '
              f'./oddchain replay {out["output"]}')
    return 0


def main_args(args) -> int:
    from .core.mcap_io import RecordingError
    from .core.recording_analysis import AnalysisError

    progress = _progress(25, 'rendered', 'frames')
    if Path(args.out).suffix.lower() == '.mcap':
        return _main_markers(args)
    try:
        size = None if args.size == 'auto' else _pair(args.size, 'x', '--size', int)
        origin = _pair(args.origin, ',', '--origin', float) if args.origin else None
        out = render(Path(args.recording), Path(args.out), 50.0 if args.fps is None else args.fps,
                     args.metres_per_pixel, size, origin,
                     args.noise, args.blur, args.seed, args.codec, args.source, progress)
    except (RenderError, RecordingError, AnalysisError, OSError) as exc:
        print(f'oddchain render: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{out["frames"]} frames ({out["duration_s"]:.2f} s at {out["fps"]:g} fps, {out["codec"]}, '
              f'{out["bytes"] / 1e6:.1f} MB, from {out["source"]}) -> {out["video"]}; calibration -> '
              f'{out["calibration"]}')
        if out['frames_leaving_the_view']:
            print(f'  warning: in {out["frames_leaving_the_view"]} frames a vertex is outside the view '
                  '(--origin, --metres-per-pixel, --size)', file=sys.stderr)
        print(f'  track it: ./oddchain track {out["video"]} --markers {out["n_markers"]} '
              f'--calibration {out["calibration"]}')
    return 0
