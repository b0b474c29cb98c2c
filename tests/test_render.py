"""``oddchain render``: a recording filmed as the lab camera films it (oddchain_nodes/render_video.py).
The full loop run -> render -> track -> analyze is in test_mcap_io (the snapping truss)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import oddchain
from oddchain_nodes.render_video import frame_indices


def test_frames_are_the_samples_nearest_the_camera_clock():
    t = np.arange(1, 600) * 0.01                   # a run's states: 0.01 ... 5.99 s (a 6 s run)
    k = frame_indices(t, 25.0)
    assert len(k) == 149 and np.allclose(t[k], np.arange(1, 150) * 0.04)
    assert list(frame_indices(np.array([0.0, 0.3, 0.6]), 10.0)) == [0, 0, 1, 1, 1, 2, 2]   # nearest, ties earlier
    assert frame_indices(np.zeros(0), 50.0).size == 0


@pytest.fixture(scope='module')
def truss_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('render') / 'truss.mcap'
    r = oddchain('run', 'truss', '--transport', 'local', '--record', str(path), '--set', 'duration=2')
    assert r.returncode == 0, r.stderr
    return path


def test_a_watchable_video_and_its_calibration(tmp_path, truss_recording):
    import cv2
    out = tmp_path / 'truss.avi'
    r = oddchain('render', str(truss_recording), str(out), '--codec', 'mjpg', '--fps', '20', '--json')
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    cal = json.loads((tmp_path / 'truss.calibration.json').read_text())
    assert info['calibration'] == str(tmp_path / 'truss.calibration.json') and cal == info['calibration_values']
    assert cal['width'] % 16 == 0 and cal['height'] % 16 == 0 and info['frames_leaving_the_view'] == 0
    cap = cv2.VideoCapture(str(out))
    n, shape = 0, None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        n, shape = n + 1, frame.shape
    cap.release()
    # a 2 s run's states are at 0.01 ... 2.00 s (after each tick): frames at 0.05 ... 2.00 s
    assert n == info['frames'] == 40 and shape[:2] == (cal['height'], cal['width'])
    human = oddchain('render', str(truss_recording), str(out), '--codec', 'mjpg')
    assert human.returncode == 0 and f'./oddchain track {out} --markers 4 --calibration' in human.stdout


def test_bad_arguments_are_named_in_one_line(tmp_path, truss_recording):
    for args, says in ((['--size', '10x10'], '--size = 10x10 is not allowed: 16 to 16384'),
                       (['--size', 'big'], "--size = 'big' is not allowed: two numbers separated by 'x'"),
                       (['--fps', '0'], '--fps = 0.0 is not allowed'),
                       (['--metres-per-pixel', '-1'], '--metres-per-pixel = -1.0 is not allowed: > 0'),
                       (['--origin', '1'], "--origin = '1' is not allowed")):
        r = oddchain('render', str(truss_recording), str(tmp_path / 'x.avi'), *args)
        assert r.returncode == 1 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
    r = oddchain('render', str(truss_recording), str(tmp_path / 'x.txt'))
    assert r.returncode == 1 and 'a video (.avi, .mkv, .mp4 or .mov), or a .mcap' in r.stderr
    r = oddchain('render', str(tmp_path / 'none.mcap'), str(tmp_path / 'x.avi'))
    assert r.returncode == 1 and 'none.mcap' in r.stderr and 'Traceback' not in r.stderr
