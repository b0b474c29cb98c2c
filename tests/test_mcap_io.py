"""The MCAP core without DDS: definitions, writing, reading back, truncation, bad files, analysis."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT, oddchain
from oddchain_nodes.core.mcap_io import (SEPARATOR, McapRecorder, RecordingError, TopicStats, message_definition,
                                         read_recording)
from oddchain_nodes.recorder_node import find_msg


def test_definition_carries_its_dependencies_once():
    text = message_definition('oddchain_msgs/msg/ChainState', find_msg)
    assert text.count(SEPARATOR) == 1
    assert 'MSG: builtin_interfaces/Time' in text and 'float64[] torques' in text
    img = message_definition('sensor_msgs/msg/Image', find_msg)
    assert 'MSG: std_msgs/Header' in img and 'MSG: builtin_interfaces/Time' in img


def test_sequence_gaps_are_counted_per_publisher():
    s = TopicStats('x')
    for seq in (1, 2, 3, 6, 7):         # 4 and 5 lost
        s.count(10, b'a', seq)
    for seq in (5, 6, 8):               # a second publisher: 4 before our first, 7 lost
        s.count(10, b'b', seq)
    assert (s.messages, s.lost, s.before_first, s.publishers) == (8, 3, 4, 2)


def _write(path, n_msgs, chunk_seconds=1e9, flush_every=None):
    from rclpy.serialization import serialize_message
    from oddchain_msgs.msg import VertexAngle
    rec = McapRecorder(path, chunk_seconds=chunk_seconds)
    rec.add_metadata('oddchain_run', {'scenario': 'unit', 'parameters': {'theta0': math.pi}})
    rec.add_topic('/chain/v00/angle', 'oddchain_msgs/msg/VertexAngle',
                  message_definition('oddchain_msgs/msg/VertexAngle', find_msg))
    sent = []
    for k in range(n_msgs):
        m = VertexAngle(tick=k, vertex=0, angle=math.pi + 0.01 * k, deviation=0.01 * k)
        data = serialize_message(m)
        sent.append(data)
        rec.write('/chain/v00/angle', data, 1_000_000_000 + k * 10_000_000, k, k + 1, b'p')
        if flush_every and (k + 1) % flush_every == 0:
            rec.flush()
    return rec, sent


def test_round_trip_with_rosbags_and_our_reader(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path = tmp_path / 'a.mcap'
    rec, sent = _write(path, 250)
    stats = rec.close()
    assert stats['messages'] == 250 and stats['lost'] == 0
    with AnyReader([path], default_typestore=get_typestore(Stores.EMPTY)) as r:
        got = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _t, raw in r.messages()]
    assert len(got) == 250
    assert [m.tick for _t, m in got] == list(range(250))
    assert all(m.angle == math.pi + 0.01 * m.tick for _t, m in got)
    ours = read_recording(path)
    assert ours.complete and [m.data for m in ours.messages] == sent
    assert ours.run_metadata()['scenario'] == 'unit'
    assert ours.recording_stats()['messages'] == 250


def test_a_cut_file_reads_up_to_its_last_complete_chunk(tmp_path):
    """SIGKILL leaves the closed chunks and maybe a torn one: all closed chunks must read back."""
    path = tmp_path / 'cut.mcap'
    rec, sent = _write(path, 350, flush_every=100)      # 3 closed chunks on disk, 50 messages pending
    three = path.read_bytes()
    rec.flush()                                          # a 4th chunk reaches the disk
    four = path.read_bytes()
    rec.close()
    cut = tmp_path / 'killed.mcap'
    cut.write_bytes(four[:len(three) + (len(four) - len(three)) // 2])     # torn inside chunk 4
    got = read_recording(cut)
    assert not got.complete
    assert [m.data for m in got.messages] == sent[:300]
    assert 'truncated recording' in got.recovered_line() and '300 messages' in got.recovered_line()
    r = oddchain('info', str(cut))
    assert r.returncode == 0 and 'truncated' in r.stdout.splitlines()[0] and 'Messages:  300' in r.stdout, r.stdout


@pytest.mark.parametrize('content,expect', [
    (None, 'no such file'), (b'', 'empty file'), (b'hello, this is not a recording', 'not an MCAP file'),
    (b'\x89MCAP0\r\n\x01\x02', 'not a readable MCAP recording'),
    # a header record whose length runs past the end: a recording killed before its first chunk was whole
    (b'\x89MCAP0\r\n\x01' + (29).to_bytes(8, 'little') + b'\x04\x00', 'cut short before anything in it can be read')])
def test_bad_files_give_one_clear_line(tmp_path, content, expect):
    path = tmp_path / 'bad.mcap'
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError, match=expect):
        read_recording(path)
    for cmd in ('analyze', 'info'):
        r = oddchain(cmd, str(path))
        assert r.returncode == 1
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0], (cmd, r.stderr)


def test_info_says_what_a_recording_holds(tmp_path):
    """``oddchain info``: topics with types, counts and rates, the run, the schedule (a cut file: below)."""
    import json
    path = tmp_path / 'step.mcap'
    scn = tmp_path / 'step.yaml'
    scn.write_text((ROOT / 'oddchain_nodes/oddchain_nodes/scenarios/truss.yaml').read_text()
                   + '\nschedule:\n  - {t: 1.0, set: {ko: 0.003}}\n')
    r = oddchain('run', str(scn), '--transport', 'local', '--record', str(path), '--set', 'duration=2')
    assert r.returncode == 0, r.stderr
    d = json.loads(oddchain('info', str(path), '--json').stdout)
    topics = {row['topic']: row for row in d['topics']}
    assert d['complete'] and d['messages'] == 2 * 200 and set(topics) == {'/chain/state', '/clock'}
    assert topics['/chain/state']['type'] == 'oddchain_msgs/msg/ChainState' and topics['/chain/state']['messages'] == 200
    assert topics['/chain/state']['rate_hz'] == pytest.approx(100.0) and topics['/chain/state']['lost'] == 0
    assert d['run']['scenario'] == 'truss' and d['run']['transport'] == 'local'
    assert d['schedule'] == [{'t': 1.0, 'set': {'ko': 0.003}}] and d['live_events'] == []
    human = oddchain('info', str(path)).stdout
    assert 'complete)' in human and 'log times 0.010 to 2.000 s' in human and 'set {"ko": 0.003}' in human
    assert any(line.split()[:4] == ['/chain/state', 'oddchain_msgs/msg/ChainState', '200', 'msgs'] for line in human.splitlines())
    # the run's own clock, from the first and last state: its log times are that clock here, so no pace.
    # Ticks 1 to 200, the state after each, as a DDS run's recording (the last is the run's final state).
    assert d['simulated'] == {'first_s': pytest.approx(0.01), 'last_s': pytest.approx(2.0), 'states': 200,
                              'first_tick': 1, 'last_tick': 200, 'realtime_factor': None}
    assert 'Simulated: 0.010 to 2.000 s of the run\'s clock, ticks 1 to 200 (200 states)' in human


def test_local_run_recording_analyses_like_the_run(tmp_path):
    """A local truss run recorded to MCAP, analysed from the file: the run's own observables."""
    import json
    path = tmp_path / 'truss.mcap'
    r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--json', '--record', str(path))
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    a = oddchain('analyze', str(path), '--json', '--plots', str(tmp_path / 'plots'))
    assert a.returncode == 0, a.stderr
    res = json.loads(a.stdout)
    assert res['source'].startswith('ground truth') and res['complete']
    assert res['snapping'] == run['snapping'] is True and not res['at_rest']
    # The file holds the states after each tick (t = dt..T), the run's summary the states before
    # (t = 0..T-dt): the same signal, one sample apart.
    assert res['snap_frequency_hz'] == pytest.approx(run['snap_frequency_hz'], rel=0.02)
    names = {p.rsplit('/', 1)[1] for p in res['plots']}
    assert {'com_spectrum.png', 'modes.png', 'phase_portrait.png', 'kymograph_angles.png',
            'kymograph_torques.png', 'locomotion.png'} <= names
    assert np.isfinite(res['velocity_along_chain_bl_s'])
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.core.recording_analysis import analyze
    assert analyze(read_recording(path))['_locomotion_axis'][0] == 'the chain'


def test_a_recording_of_a_chain_at_rest_has_no_dominant_frequency(tmp_path):
    """A truss below its onset (ko/B = 0.1) rests polarised: analysed from its recording it is at rest
    (no hinge swings by more than 2 encoder counts, the encoder's count from the recorded
    parameters), with no dominant frequency; the snapping truss of the test above is not at rest."""
    import json
    path = tmp_path / 'resting.mcap'
    r = oddchain('run', 'truss', '--transport', 'local', '--duration', '6', '--set', 'ko=0.002', '--json',
                 '--record', str(path))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['snapping'] is False
    from oddchain_nodes.core.mcap_io import read_recording
    from oddchain_nodes.core.recording_analysis import analyze
    res = analyze(read_recording(path))
    assert res['at_rest'] and res['dominant_frequency_hz'] == 0.0, res
    assert res['frequency_source'].startswith('none: the chain is at rest'), res['frequency_source']


@pytest.mark.parametrize('scenario, overrides, keys', [
    ('walker', ['tilt=0.1', 'duration=20'], ('velocity_m_s', 'com_stroke_m', 'ground_slip_m', 'frequency_hz')),
    ('wave', [], ('wave_travel_vertices', 'wave_speed_vertices_per_s')),
    ('crawler', ['duration=20'], ('velocity_m_s', 'frequency_hz')),
])
def test_a_recording_gets_its_scenarios_observables(tmp_path, scenario, overrides, keys):
    """analyze rebuilds the scenario from the recorded parameters and computes what the run reported
    (the walker's velocity along its rail, the wave's direction), not only the generic figures."""
    import json
    path = tmp_path / f'{scenario}.mcap'
    sets = [a for o in overrides for a in ('--set', o)]
    r = oddchain('run', scenario, '--transport', 'local', '--json', '--record', str(path), *sets)
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    a = oddchain('analyze', str(path), '--json')
    assert a.returncode == 0, a.stderr
    res = json.loads(a.stdout)
    for k in keys:   # one sample apart (see above): equal to within 2 %
        assert res[k] == pytest.approx(run[k], rel=0.02), k
    direction = 'wave_direction' if scenario == 'wave' else 'shape_wave_direction'
    assert res[direction] == run[direction] != 0
    if scenario == 'crawler':   # it crawls along its chain: the generic velocity is the run's, by the same rule
        assert abs(run['velocity_m_s']) > 1e-3
        assert res['velocity_along_chain_m_s'] == pytest.approx(run['velocity_m_s'], rel=0.02)
    if scenario == 'walker':
        assert run['velocity_m_s'] < 0 and abs(res['velocity_m_s']) > 1e-4     # walks toward the lean
        # The locomotion figure is along the rail it walks on (along the chain it would show the lowering).
        from oddchain_nodes.core.mcap_io import read_recording
        from oddchain_nodes.core.recording_analysis import analyze, write_plots
        full = analyze(read_recording(path))
        write_plots(full, tmp_path / 'plots')
        assert full['_locomotion_axis'][0] == 'the rail'
        # and its title is the run's velocity (the same fit: one sample apart, as above)
        assert full['_locomotion_m_s'] == pytest.approx(run['velocity_m_s'], rel=0.02)


SCHEDULED_SATURATION = """
name: chain-tau-step
description: a free 8-vertex chain kicked, its motors' saturation lowered at t = 2 s
parameters:
  n_vertices: 8
  material: agilus-6mm
  left_end: free
  right_end: free
  mass: 0.2
  ko: 0.034
  initial_kick: 5.0e-3
  duration: 4.0
  analysis: generic
schedule:
  - {t: 2.0, set: {tau_max: 0.001}}
"""


def test_a_generic_recording_gets_the_runs_saturated_fraction_against_its_scheduled_tau_max(tmp_path):
    """A generic run's recording gives its saturated_fraction too (it had none), counted against the
    tau_max the recorded schedule sets for the analysed half (0.001 N m, not the scenario's 0.012)."""
    import json
    scenario = tmp_path / 'tau_step.yaml'
    scenario.write_text(SCHEDULED_SATURATION)
    path = tmp_path / 'tau_step.mcap'
    r = oddchain('run', str(scenario), '--transport', 'local', '--json', '--record', str(path))
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    a = oddchain('analyze', str(path), '--json')
    assert a.returncode == 0, a.stderr
    res = json.loads(a.stdout)
    assert run['saturated_fraction'] > 0.2 and run['max_abs_torque_nm'] < 0.012
    assert res['saturated_fraction'] == pytest.approx(run['saturated_fraction'], rel=0.02)


TRUSS_SETUP = ('left_end=clamped', 'right_end=clamped', 'clamp_anchor=true', 'analysis=truss', 'material=silicone',
               'ko=0.006')      # what the video cannot show: the truss scenario's set-up


def test_a_video_of_a_run_tracked_into_a_recording_gives_the_runs_analysis(tmp_path):
    """A snapping truss rendered to a lossless video at 25 fps (as a lab camera films it), tracked with
    ``track --record`` and analysed: the same snapping, frequency, angles and modes as the ground truth
    of its own recording, and no torque figures (a video has none). The snaps move markers by up to
    30 mm between frames: the tracker's centroid was 11 mm off at their turns, until a marker found
    far from its prediction was measured again in a window centred on it."""
    import json

    from oddchain_nodes.core.recording_analysis import trajectory
    truth_path, video, tracked = tmp_path / 'truss.mcap', tmp_path / 'truss.avi', tmp_path / 'video.mcap'
    r = oddchain('run', 'truss', '--transport', 'local', '--record', str(truth_path), '--set', 'duration=6')
    assert r.returncode == 0, r.stderr
    truth = trajectory(read_recording(truth_path), 'state')
    frames = np.nonzero(np.abs(truth.t / 0.04 - np.round(truth.t / 0.04)) < 1e-6)[0]      # 25 fps
    # filmed by `oddchain render` (the camera node's renderer; the frame fitted to the chain, 1 mm/px)
    r = oddchain('render', str(truth_path), str(video), '--fps', '25', '--seed', '6', '--json')
    assert r.returncode == 0, r.stderr
    filmed = json.loads(r.stdout)
    assert filmed['frames'] == len(frames) and filmed['frames_leaving_the_view'] == 0
    cal = ['--calibration', filmed['calibration']]
    sets = [a for s in TRUSS_SETUP for a in ('--set', s)]
    r = oddchain('track', str(video), '--markers', '4', '--record', str(tracked), *cal, *sets)
    assert r.returncode == 0 and f'{len(frames)} frames' in r.stdout, r.stderr
    seen = trajectory(read_recording(tracked), 'markers')
    err = np.linalg.norm(seen.positions - truth.positions[frames], axis=2)
    assert np.max(err) < 2e-3, np.max(err)                         # [m]; 11 mm before the re-centring
    res = [json.loads(oddchain('analyze', str(p), '--json').stdout) for p in (truth_path, tracked)]
    ours, lab = res
    assert ours['snapping'] and lab['snapping'] and lab['source'].startswith('tracked markers')
    assert lab['snap_frequency_hz'] == pytest.approx(ours['snap_frequency_hz'], rel=0.02)
    assert lab['dtheta_rms_rad'] == pytest.approx(ours['dtheta_rms_rad'], rel=0.03)
    assert lab['theta_s_peak_to_peak_rad'] == pytest.approx(ours['theta_s_peak_to_peak_rad'], rel=0.05)
    assert np.allclose(lab['mode_rms'], ours['mode_rms'], atol=0.02)
    assert 'max_abs_torque_nm' not in lab and 'unknown' in lab['torques'] and ours['max_abs_torque_nm'] > 0
    # The set-up named as a scenario instead: the same analysis of the same tracks.
    named = tmp_path / 'named.mcap'
    r = oddchain('track', str(video), '--markers', '4', '--record', str(named), *cal, '--scenario', 'truss')
    assert r.returncode == 0, r.stderr
    again = json.loads(oddchain('analyze', str(named), '--json').stdout)
    assert again['scenario'] == 'truss' and again['snapping']
    for k in ('snap_frequency_hz', 'dtheta_rms_rad', 'theta_s_peak_to_peak_rad'):
        assert again[k] == pytest.approx(lab[k], rel=1e-6), k     # arm_length 0.075 against the tracked
    r = oddchain('track', str(video), '--markers', '4', '--record', str(named), *cal, '--scenario', 'crawler')
    assert r.returncode == 1 and 'n_vertices = 6' in r.stderr and '--markers 4' in r.stderr, r.stderr


def _tracked(truth, frames: np.ndarray) -> dict:
    """What ``track_video`` returns for a perfect tracker that saw ``frames`` (indices of the truth)."""
    return {'video': 'synthetic', 'fps': 50, 'valid_fraction': 1.0, 'calibration': {}, 'n_markers': 4,
            'frames': [{'t': float(truth.t[k] - truth.t[0]),
                        'markers': [{'id': i, 'x_m': float(x), 'y_m': float(y), 'x_px': 0.0, 'y_px': 0.0,
                                     'valid': True} for i, (x, y) in enumerate(truth.positions[k])]}
                       for k in frames]}


def test_frames_missing_unevenly_neither_move_the_analysis_window_nor_the_frequency(tmp_path):
    """A tracker that drops frames to keep up (the camera test allows 10 %) leaves gaps in the frames'
    times. Cut by sample count, the window moved late by half the frames missing before it, and an FFT
    that took the frames as evenly spaced read the frequency high: 30 frames dropped before 4 s and 10
    after put the window at 4.2 s instead of 4.0 s and read 1.803 Hz instead of 1.665 Hz (+8 %). The
    window is cut in time and the missing frames are filled (and counted): the same figures."""
    from oddchain_nodes.core.recording_analysis import analyze, trajectory
    from oddchain_nodes.track_video import write_recording
    truth_path = tmp_path / 'truss.mcap'
    r = oddchain('run', 'truss', '--transport', 'local', '--record', str(truth_path), '--set', 'duration=8')
    assert r.returncode == 0, r.stderr
    truth = trajectory(read_recording(truth_path), 'state')
    every = np.arange(0, len(truth.t), 2)                          # 50 fps of the 100 Hz states
    rng = np.random.default_rng(1)
    before = every[(every > 0) & (truth.t[every] < truth.t[0] + 4.0)]
    after = every[(truth.t[every] > truth.t[0] + 4.1) & (every < every[-1])]
    gone = np.concatenate([rng.choice(before, 30, replace=False), rng.choice(after, 10, replace=False)])
    res = {}
    for name, frames in (('all', every), ('dropped', np.setdiff1d(every, gone))):
        write_recording(_tracked(truth, frames), tmp_path / f'{name}.mcap',
                        dict(s.split('=') for s in TRUSS_SETUP))
        res[name] = analyze(read_recording(tmp_path / f'{name}.mcap'))
    full, dropped = res['all'], res['dropped']
    assert full['frames'] == len(every) and full['frames_filled'] == 0 and full['snapping']
    assert dropped['frames'] == len(every) - 40 and dropped['frames_filled'] == 40
    assert dropped['analysis_window_s'] == full['analysis_window_s']
    assert dropped['snap_frequency_hz'] == pytest.approx(full['snap_frequency_hz'], rel=0.01)
