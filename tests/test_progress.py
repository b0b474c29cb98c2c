"""sim_bridge/progress.py: the bridge's tick for the terminal that started the run (pure)."""
import time

from sim_bridge.progress import ProgressFile, read_progress


def test_the_tick_is_written_a_few_times_a_second_and_always_at_the_last_tick(tmp_path):
    path = tmp_path / 'progress'
    assert read_progress(path) is None                 # not there yet
    p = ProgressFile(path, 500, interval_s=0.05)
    p.update(1)
    assert read_progress(path) == (1, 500)
    p.update(2)                                        # within the interval: not written
    assert read_progress(path) == (1, 500)
    time.sleep(0.06)
    p.update(120)
    assert read_progress(path) == (120, 500)
    time.sleep(0.06)
    p.update(9)                                        # a shorter number over a longer one: no leftovers
    assert read_progress(path) == (9, 500)
    p.update(500)                                      # the last tick, at once
    assert read_progress(path) == (500, 500)
    p.close()
    path.write_text('garbage')
    assert read_progress(path) is None


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_tick_that_stands_still_for_the_timeout_and_its_grace_is_a_stall_and_any_change_is_progress():
    from sim_bridge.progress import StallWatch
    clock = _Clock()
    w = StallWatch(8.0, grace=2.0, clock=clock)
    assert w.look(None) is None                      # before the first reading: not judged
    clock.t = 100.0
    assert w.look(None) is None
    assert w.look((5, 100)) is None                  # the first reading starts the watch
    clock.t = 109.9
    assert w.look((5, 100)) is None
    assert w.look((3, 100)) is None                  # set back (a live reset): still a change
    clock.t = 119.8
    assert w.look((3, 100)) is None
    clock.t = 120.0
    assert w.look((3, 100)) == "the bridge's tick has stood at 3 of 100 for 10 s"
    assert w.look((4, 100)) is None
    clock.t = 125.0
    assert w.look((100, 100)) is None                # the last tick: now it has to end
    clock.t = 135.0
    assert w.look((100, 100)) == 'the bridge has not ended 10 s after its last tick (100)'


def test_no_timeout_is_never_a_stall():
    from sim_bridge.progress import StallWatch
    clock = _Clock()
    for timeout in (None, 0, 0.0, -1):
        w = StallWatch(timeout, grace=2.0, clock=clock)
        w.look((1, 10))
        clock.t += 1e6
        assert w.look((1, 10)) is None
