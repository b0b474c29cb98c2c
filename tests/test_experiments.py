"""The paper's qualitative facts, each from a real DDS run of its scenario (issue 6).

One-way waves (paper Fig. 2): in the unbuckled 22-vertex chain a kick of the middle vertex sends
the bending one way, and the way flips with the sign of ko; a passive chain's bump stays in place.
"""
from __future__ import annotations

import pytest

from conftest import assert_no_leftovers
from oddchain_nodes.core.local_run import run_local
from oddchain_nodes.core.scenario import load
from oddchain_nodes.dds_run import run_dds

pytestmark = pytest.mark.integration

WAVE_DURATION = '2.0'          # [s]: the wave moves ~3 vertices in 2 s at ko = 34 mN m/rad


def _wave(ko: float) -> dict:
    overrides = {'ko': str(ko), 'duration': WAVE_DURATION}
    out = run_dds(load('wave', overrides), overrides, clock='lockstep', say=lambda s: None)
    assert out['launcher_exit_code'] == 0 and out['tick_timeouts'] == 0, out
    assert out['processes'] == 23
    assert_no_leftovers(out['pids'].values())
    return out


def test_wave_direction_flips_with_the_sign_of_ko_over_dds():
    plus, minus = _wave(0.034), _wave(-0.034)
    assert plus['kick_vertex'] == minus['kick_vertex'] == 11
    assert plus['wave_direction'] == -minus['wave_direction'] != 0, (plus, minus)
    # The bending goes to one side of the kick: most of it, not a small bias.
    assert abs(plus['wave_asymmetry']) > 0.5 and abs(minus['wave_asymmetry']) > 0.5
    assert plus['wave_asymmetry'] * minus['wave_asymmetry'] < 0


def test_passive_chain_bump_does_not_travel():
    passive = run_local(load('wave', {'ko': '0', 'duration': WAVE_DURATION})).summary
    assert passive['wave_direction'] == 0 and abs(passive['wave_asymmetry']) < 0.05, passive
