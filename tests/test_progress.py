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
