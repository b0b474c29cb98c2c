"""The chain drawn for RViz2 / Foxglove: the pure markers (core/chain_markers.py), their copy into a
recording (``render IN.mcap OUT.mcap``, viz_node.add_markers) and the live viz node over DDS
(``oddchain viz``) recorded by the run's own recorder."""
from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from conftest import ROOT, assert_no_leftovers, children, oddchain, reap, wait_for
from oddchain_nodes.core.chain_markers import (BLUE, DARK, GREY, LINE_LIST, LINE_STRIP, RED, SPHERE_LIST, Scene,
                                               chain_markers, scene_from_metadata, torque_colour)

VIZ = '/chain/visualization'


def _rgb(c) -> tuple:
    return tuple(round(c[k], 6) for k in ('r', 'g', 'b'))


def _close(a, b) -> bool:
    return np.allclose(a, b, atol=1e-9)


# ------------------------------------------------------------------ pure
def test_the_torque_colour_runs_from_blue_through_grey_to_red_and_is_clipped():
    assert torque_colour(0.0, 0.012) == GREY
    assert _close(torque_colour(0.012, 0.012), RED) and _close(torque_colour(-0.012, 0.012), BLUE)
    assert _close(torque_colour(5.0, 0.012), RED) and _close(torque_colour(-5.0, 0.012), BLUE)   # saturated
    half = torque_colour(0.006, 0.012)
    assert _close(half, [(g + r) / 2 for g, r in zip(GREY, RED)])
    assert torque_colour(math.nan, 0.012) == GREY and torque_colour(0.01, 0.0) == GREY


def test_one_state_gives_bonds_vertices_ground_label_and_obstacles_in_the_table_plane():
    x, y = [0.0, 0.075, 0.15], [0.1, 0.12, 0.1]
    scene = Scene(tau_max=0.01, ground_y=-0.02, obstacles=[(0.3, 0.0, 0.05)], motors=[False, True, True])
    ms = {m['ns']: m for m in chain_markers(x, y, [0.0, 0.01, -0.005], scene, sim_time=1.5, tick=150)}
    assert set(ms) == {'bonds', 'vertices', 'ground', 'label', 'obstacles'}
    assert ms['bonds']['type'] == LINE_STRIP and ms['vertices']['type'] == SPHERE_LIST
    for ns in ('bonds', 'vertices'):
        assert [(p['x'], p['y'], p['z']) for p in ms[ns]['points']] == list(zip(x, y, [0.0] * 3))
    cols = [_rgb(c) for c in ms['vertices']['colors']]
    assert cols[0] == _rgb(dict(zip('rgb', DARK)))                       # no motor
    assert cols[1] == _rgb(dict(zip('rgb', RED)))                        # +tau_max
    assert _close(cols[2], [(g + b) / 2 for g, b in zip(GREY, BLUE)])    # -tau_max / 2
    g = ms['ground']
    assert g['type'] == LINE_LIST and [p['y'] for p in g['points']] == [-0.02, -0.02]
    assert g['points'][0]['x'] < 0.0 and g['points'][1]['x'] > 0.15
    assert ms['obstacles']['pose']['position']['x'] == 0.3 and ms['obstacles']['scale']['x'] == pytest.approx(0.1)
    assert ms['label']['text'] == 't = 1.50 s   tick 150'
    bare = {m['ns'] for m in chain_markers(x, y, [0.0] * 3, Scene())}
    assert bare == {'bonds', 'vertices', 'label'}                        # no ground, no obstacles


def test_positions_that_are_not_finite_are_left_out_and_a_bad_state_is_refused():
    ms = {m['ns']: m for m in chain_markers([0.0, math.nan, 0.15], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], Scene())}
    assert [p['x'] for p in ms['vertices']['points']] == [0.0, 0.15] and len(ms['vertices']['colors']) == 2
    with pytest.raises(ValueError, match='x has 3 positions and y 2'):
        chain_markers([0.0, 0.1, 0.2], [0.0, 0.1], [0.0] * 3, Scene())


def test_the_scene_comes_from_the_runs_metadata_with_the_engines_ground_line():
    from sim_bridge.physics import ChainEngine

    from oddchain_nodes.core.scenario import load
    from oddchain_nodes.dds_run import run_metadata
    walker = load('walker', {'disabled_vertices': '[2]'})
    sc = scene_from_metadata(run_metadata(walker, {'disabled_vertices': '[2]'}, 'lockstep'))
    eng = ChainEngine(walker.chain)
    assert sc.ground_y == pytest.approx(eng.ground_y) and sc.ground_y != 0.0       # the lowered foot's line
    assert sc.tau_max == walker.chain.tau_max
    assert sc.motors == [bool(h) and i != 2 for i, h in enumerate(eng.has_hinge)]
    truss = scene_from_metadata(run_metadata(load('truss'), {}, 'lockstep'))
    assert truss.ground_y is None and all(truss.motors)
    assert scene_from_metadata({'parameters': {'n_vertices': -3}}) == Scene()         # not a scenario: the default


# ------------------------------------------------------------------ a recording with the markers added
def _check_markers_against_states(contents, scene: Scene) -> int:
    """Every marker array in ``contents`` (decoded from the file's own schema, as Foxglove does) draws
    a recorded state with its stamp: the vertices at its positions, coloured by its torques; the
    ground at the scene's line. Returns how many were checked."""
    states = {(s.stamp.sec, s.stamp.nanosec): s for _m, s in contents.decoded('/chain/state')}
    arrays = contents.decoded(VIZ)
    for _m, arr in arrays:
        ms = {m.ns: m for m in arr.markers}
        v = ms['vertices']
        s = states[(v.header.stamp.sec, v.header.stamp.nanosec)]
        assert v.header.frame_id == 'map'
        assert _close([p.x for p in v.points], s.x) and _close([p.y for p in v.points], s.y)
        want = [torque_colour(t, scene.tau_max) if on else DARK for t, on in zip(s.torques, scene.motors)]
        assert np.allclose([(c.r, c.g, c.b) for c in v.colors], want, atol=1e-6)      # float32 colours
        assert _close([p.x for p in ms['bonds'].points], s.x)
        if scene.ground_y is not None:
            assert _close([p.y for p in ms['ground'].points], [scene.ground_y] * 2)
    return len(arrays)


@pytest.fixture(scope='module')
def walker_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('viz') / 'walker.mcap'
    r = oddchain('run', 'walker', '--transport', 'local', '--record', str(path), '--set', 'duration=3')
    assert r.returncode == 0, r.stderr
    return path


def test_render_to_mcap_copies_the_recording_and_adds_the_chain_drawn_from_its_states(tmp_path, walker_recording):
    from oddchain_nodes.core.mcap_io import read_recording
    out = tmp_path / 'walker_viz.mcap'
    r = oddchain('render', str(walker_recording), str(out), '--fps', '20', '--json')
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    src, dst = read_recording(walker_recording), read_recording(out)
    assert dst.complete and info['marker_arrays'] == dst.count(VIZ)
    assert dst.topics[VIZ] == 'visualization_msgs/msg/MarkerArray'
    for topic in src.topics:                                    # every record copied as it was
        a = [(m.log_time_ns, m.data) for m in src.messages if m.topic == topic]
        assert a == [(m.log_time_ns, m.data) for m in dst.messages if m.topic == topic], topic
    assert dst.run_metadata() == src.run_metadata()
    assert dst.recording_stats()['visualization']['marker_arrays'] == info['marker_arrays']
    # 20 per simulated second of a 3 s run, the first state at or after each k / 20 s
    assert abs(info['marker_arrays'] - 20 * 3) <= 1
    scene = scene_from_metadata(src.run_metadata())
    assert scene.ground_y is not None
    assert _check_markers_against_states(dst, scene) == info['marker_arrays']
    analysed = oddchain('analyze', str(out), '--json')                 # still a recording like any other
    assert analysed.returncode == 0, analysed.stderr


def test_render_to_mcap_refuses_itself_a_second_pass_and_a_recording_without_states(tmp_path, walker_recording):
    same = oddchain('render', str(walker_recording), str(walker_recording))
    assert same.returncode == 1 and 'it is the recording itself' in same.stderr
    once = tmp_path / 'once.mcap'
    assert oddchain('render', str(walker_recording), str(once)).returncode == 0
    twice = oddchain('render', str(once), str(tmp_path / 'twice.mcap'))
    assert twice.returncode == 1 and 'already has /chain/visualization' in twice.stderr
    bad = oddchain('render', str(walker_recording), str(tmp_path / 'x.mcap'), '--fps', '0')
    assert bad.returncode == 1 and '--fps = 0.0 is not allowed' in bad.stderr


# ------------------------------------------------------------------ live, over DDS
@pytest.mark.integration
def test_the_viz_node_draws_a_realtime_run_and_the_runs_recorder_records_it(tmp_path):
    """``oddchain viz`` joins a realtime crawler over DDS; the run's own recorder discovers its
    /chain/visualization and records it beside the states. Every recorded marker array draws a
    recorded state (same stamp, same positions, colours from its torques, the crawler's ground line),
    at no more than the asked rate; the viz command ends by itself when the run does."""
    from oddchain_nodes.core.mcap_io import read_recording
    work, rec = tmp_path / 'work', tmp_path / 'crawler.mcap'
    # 12 s: the run's recorder records the markers only once the viz process knows of it, and a process
    # that joins a run learns of most of its participants from their periodic announcement, up to 3 s
    # on (README Known gaps, discovery): an 8 s run once got 35 of the 84 marker arrays drawn (CI,
    # 2026-12-22), under the 40 asked for below.
    run = subprocess.Popen([str(ROOT / 'oddchain'), 'run', 'crawler', '--clock', 'realtime', '--duration', '12',
                            '--record', str(rec), '--json', '--work-dir', str(work)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    viz = None
    try:
        log = work / 'logs' / 'chain_bridge.log'
        wait_for(lambda: log.is_file() and 'first tick done' in log.read_text() or run.poll() is not None, 120,
                 what='the first tick')
        nodes = children(run.pid)
        viz = subprocess.Popen([str(ROOT / 'oddchain'), 'viz', '--rate', '20', '--json', '--timeout', '20'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        v_out, v_err = viz.communicate(timeout=120)
        out, err = run.communicate(timeout=120)
    finally:
        reap(viz, run)
    assert run.returncode == 0, err
    assert viz.returncode == 0, v_err
    summary = json.loads(v_out)
    assert summary['stopped_because'] == 'run ended' and summary['scene'] is True, summary
    c = read_recording(rec)
    scene = scene_from_metadata(c.run_metadata())
    assert scene.ground_y is not None
    n = _check_markers_against_states(c, scene)
    assert n >= 40, (n, summary)                      # ~20 Hz over at least 2 s of the 12 s run
    times = [m.log_time_ns * 1e-9 for m in c.messages if m.topic == VIZ]
    assert len(times) / (times[-1] - times[0]) <= 20 * 1.1
    assert_no_leftovers(nodes + [viz.pid])
