"""The benchmark's machine probe (``bench.wakeup_probe``): its figures, and that a SCHED_FIFO probe
leaves the calling thread at normal scheduling (the DDS runs the benchmark starts after it would
otherwise inherit FIFO)."""
import os

from oddchain_nodes.bench import FIFO_PRIORITY, wakeup_probe


def test_wakeup_probe_figures_are_ordered_and_count_the_sleeps():
    w = wakeup_probe(0.2, 0.001)
    assert w['priority'] == 0 and w['duration_s'] == 0.2 and w['sleep_ms'] == 1.0
    # 1 ms sleeps over 0.2 s: at most 200 of them, and at least one per 100 ms stall of the machine.
    assert 2 <= w['sleeps'] <= 200
    assert 0 <= w['median'] <= w['p99'] <= w['p999'] <= w['max']
    assert w['over_30ms_per_min'] <= w['over_10ms_per_min']


def test_fifo_probe_restores_normal_scheduling():
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    w = wakeup_probe(0.05, 0.001, FIFO_PRIORITY)
    assert w['priority'] in (0, FIFO_PRIORITY)          # 0 where FIFO is refused (no CAP_SYS_NICE)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    assert os.sched_getparam(0).sched_priority == 0


def test_bench_physics_times_the_user_controller_beside_the_papers_law():
    from oddchain_nodes.bench import BENCH_CONTROLLER, _controller_cost
    c = _controller_cost(True, [{'n_vertices': 22, 'ticks_per_s': 1000.0}])
    assert c['controller'] == BENCH_CONTROLLER and c['n_vertices'] == 22
    assert c['paper_law_us_per_tick'] > 0 and c['user_law_us_per_tick'] > 0 and c['engine_us_per_tick'] == 1000.0
    assert c['ratio'] == c['user_law_us_per_tick'] / c['paper_law_us_per_tick']


def test_bench_tracker_films_the_snapping_truss_with_and_without_the_recentring():
    """The tracker bench's snap row: a truss snapping at 25 fps, our tracker with the re-centring of
    far-off markers and without it, on the same frames (accuracy, not timing)."""
    from oddchain_nodes.bench import _snap_row
    row = _snap_row(True)
    assert row['frames'] == 75 and row['max_move_per_frame_mm'] > 15
    assert row['recentred']['max_error_mm'] < 2.0 < row['not_recentred']['max_error_mm']
