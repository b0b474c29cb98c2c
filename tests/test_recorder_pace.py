"""The lockstep run's pace against its recorders (sim_bridge.recorder_pace): pure, no ROS."""
import pytest

import os
import subprocess
import sys
import time

from sim_bridge.recorder_pace import GONE_CHECK_S, RecorderPace, process_alive


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def pace(expected=(), lag=200, wait_s=5.0):
    clock = Clock()
    return RecorderPace(lag, wait_s, expected, clock=clock), clock


def test_without_recorders_the_run_never_waits():
    p, _ = pace()
    p.keep_behind(10_000, spin=lambda: pytest.fail('spun'), warn=pytest.fail)
    assert p.summary() == {'ticks': 0, 'seconds': 0.0, 'max_ahead_ticks': 0, 'recorders': [], 'gone': [],
                           'gave_up_on': [], 'gave_up': False}


def test_the_runs_own_recorder_is_waited_for_before_its_first_word():
    p, clock = pace(expected=['/chain/recorder'])
    p.keep_behind(199, spin=lambda: pytest.fail('spun'), warn=pytest.fail)     # 200 ahead of tick -1: not yet
    spins = []

    def spin():
        clock.t += 0.02
        spins.append(clock.t)
        if len(spins) == 3:
            p.heard('/chain/recorder', 1)
    p.keep_behind(200, spin, warn=pytest.fail)                                  # 201 ahead
    assert len(spins) == 3
    s = p.summary()
    assert s['ticks'] == 1 and s['seconds'] == pytest.approx(0.06) and s['max_ahead_ticks'] == 200, s


def test_the_run_keeps_behind_the_slowest_of_several_and_a_joiner_counts_from_its_first_word():
    p, clock = pace(expected=['/chain/recorder'])
    p.heard('/chain/recorder', 500)
    p.keep_behind(650, spin=pytest.fail, warn=pytest.fail)
    p.heard('/oddchain/record_7', 440)              # joins at tick 440
    assert p.slowest() == ('/oddchain/record_7', 440)
    words = iter([('/oddchain/record_7', 445), ('/chain/recorder', 700), ('/oddchain/record_7', 460)])

    def spin():
        clock.t += 0.02
        p.heard(*next(words))
    p.keep_behind(660, spin, warn=pytest.fail)       # 220 ahead of the joiner: waits until it is at 460
    assert p.slowest() == ('/oddchain/record_7', 460)
    s = p.summary()
    assert s['ticks'] == 1 and s['max_ahead_ticks'] == 200 and s['recorders'] == ['/chain/recorder', '/oddchain/record_7']
    # a word about an older tick (out of order) does not move it back
    p.heard('/oddchain/record_7', 450)
    assert p.slowest() == ('/oddchain/record_7', 460)


def test_a_recorder_that_leaves_is_not_waited_for_again():
    p, _ = pace(expected=['/chain/recorder'])
    p.heard('/chain/recorder', 100)
    p.heard('/oddchain/record_7', 90)
    p.leaves('/oddchain/record_7')
    p.heard('/oddchain/record_7', 96)               # a word that was on its way: ignored
    assert p.slowest() == ('/chain/recorder', 100)
    p.keep_behind(300, spin=pytest.fail, warn=pytest.fail)
    assert p.summary()['gave_up'] is False and p.left == ['/oddchain/record_7']
    # one whose leaving word is the first taken (its progress came later, or not at all) is heard of
    p.leaves('/oddchain/record_8')
    p.heard('/oddchain/record_8', 50)
    assert p.slowest() == ('/chain/recorder', 100) and p.left == ['/oddchain/record_7', '/oddchain/record_8']
    assert p.summary()['recorders'] == ['/chain/recorder', '/oddchain/record_7', '/oddchain/record_8']


def test_a_recorder_that_gets_no_further_is_given_up_after_wait_s_and_the_others_are_still_waited_for():
    p, clock = pace(expected=['/chain/recorder'], wait_s=5.0)
    p.heard('/chain/recorder', 1000)
    p.heard('/oddchain/record_7', 900)
    said = []

    def spin():                                      # the run's recorder goes on, the joiner hangs
        clock.t += 0.5
        p.heard('/chain/recorder', 1000)
    p.keep_behind(1150, spin, said.append)
    assert said == ['tick 1150: the recorder /oddchain/record_7 is still at tick 900 after 5 s; '
                    'the run no longer waits for it']
    s = p.summary()
    assert s['gave_up'] is True and s['gave_up_on'] == ['/oddchain/record_7'] and s['ticks'] == 1
    assert 5.0 < s['seconds'] <= 5.5
    p.heard('/oddchain/record_7', 1100)              # it comes back: still not waited for
    assert p.slowest() == ('/chain/recorder', 1000)

    def spin2():
        clock.t += 0.5
        p.heard('/chain/recorder', 1010)
    p.keep_behind(1210, spin2, said.append)          # the run's recorder is still waited for
    assert p.slowest() == ('/chain/recorder', 1010) and len(said) == 1


def test_a_recorder_that_ended_after_its_leaving_word_was_acknowledged_is_not_taken_for_gone():
    """The bridge held up (SIGSTOP) while a recorder leaves: on resuming, DDS's threads take the word
    into the bridge's reader and acknowledge it, the recorder ends, and the pace finds it not alive
    before it has spun again. The word is there: the spin before calling it gone takes it."""
    p, clock = pace(expected=['/chain/recorder'], wait_s=5.0)
    p.heard('/chain/recorder', 1000)
    p.heard('/oddchain/record_7', 900)
    waiting = []

    def spin():
        if waiting:                                  # the spin after the resume: the word is in the reader
            p.leaves('/oddchain/record_7')
        else:                                        # the bridge was held up 1.5 s in this one
            clock.t += 1.5
            waiting.append(True)
    p.keep_behind(1150, spin, warn=pytest.fail, alive=lambda name: name != '/oddchain/record_7')
    s = p.summary()
    assert s['gone'] == [] and p.left == ['/oddchain/record_7'] and not s['gave_up'], s


def test_a_recorder_that_catches_up_slowly_is_waited_for_as_long_as_it_gets_further():
    p, clock = pace(expected=['/chain/recorder'], wait_s=1.0)
    p.heard('/chain/recorder', 0)
    at = [0]

    def spin():                                      # one tick further every 0.9 s: never 1 s without
        clock.t += 0.9
        at[0] += 1
        p.heard('/chain/recorder', at[0])
    p.keep_behind(210, spin, warn=pytest.fail)
    assert at[0] == 10 and p.summary()['gave_up'] is False


def test_a_recorder_that_is_gone_is_dropped_once_it_gets_no_further_and_not_given_up_after_wait_s():
    p, clock = pace(expected=['/chain/recorder'], wait_s=5.0)
    p.heard('/chain/recorder', 1000)
    p.heard('/oddchain/record_7', 900)                # killed (SIGKILL) after this: no word that it leaves
    asked, said = [], []

    def spin():
        clock.t += 0.05
        p.heard('/chain/recorder', 1000)
    p.keep_behind(1150, spin, said.append, alive=lambda name: asked.append(name) or name != '/oddchain/record_7')
    assert said == ['tick 1150: the recorder /oddchain/record_7 is gone (at tick 900, without a word); '
                    'the run no longer waits for it']
    s = p.summary()
    assert s['gone'] == ['/oddchain/record_7'] and s['gave_up_on'] == [] and not s['gave_up'], s
    assert GONE_CHECK_S < s['seconds'] <= GONE_CHECK_S + 0.1 and asked == ['/oddchain/record_7']
    # one that is there (stopped, say) is waited for as before
    p2, clock2 = pace(expected=['/chain/recorder'], wait_s=1.0)
    p2.heard('/chain/recorder', 0)

    def spin2():
        clock2.t += 0.05
    p2.keep_behind(300, spin2, said.append, alive=lambda name: True)
    assert p2.summary()['gave_up_on'] == ['/chain/recorder'] and p2.summary()['gone'] == []


def test_a_process_is_alive_until_it_exits_and_a_zombie_counts_as_gone():
    assert process_alive(os.getpid())
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
    try:
        assert process_alive(child.pid)
        child.kill()
        for _ in range(200):                      # killed, not yet reaped: a zombie
            if not process_alive(child.pid):
                break
            time.sleep(0.01)
        assert not process_alive(child.pid)
    finally:
        child.kill()
        child.wait()
    assert not process_alive(child.pid)


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match='lag_ticks = 0'):
        RecorderPace(0, 5.0)
    with pytest.raises(ValueError, match='wait_s = 0'):
        RecorderPace(200, 0.0)
