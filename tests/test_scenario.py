"""Scenario validation: every bad input refused before the run, with field, value and range."""
import math

import pytest

from oddchain_nodes.core.scenario import build, load
from sim_bridge.physics import ParameterError


@pytest.mark.parametrize('key,value,expect', [
    ('n_vertices', 1, 'n_vertices = 1'),
    ('hinge_stiffness', -0.01, 'hinge_stiffness'),
    ('hinge_damping', -1.0, 'hinge_damping'),
    ('mass', -0.2, 'mass = -0.2'),
    ('ko', math.nan, 'ko'),
    ('tau_max', math.inf, 'tau_max'),
    ('strain', 1.2, 'strain = 1.2'),
    ('duration', -1.0, 'duration'),
    ('rt_priority', 100, 'rt_priority = 100'),
])
def test_bad_values_refused_with_field_and_range(key, value, expect):
    with pytest.raises(ParameterError) as err:
        load('truss', {key: value})
    msg = str(err.value)
    assert expect in msg and 'not allowed' in msg and '\n' not in msg


def test_compression_needs_fixed_ends():
    with pytest.raises(ParameterError, match='strain'):
        build('x', '', {'n_vertices': 5, 'strain': 0.1, 'left_end': 'free', 'right_end': 'clamped'})


def test_set_strings_are_typed():
    s = load('truss', {'ko': '5e-3', 'n_vertices': '4', 'clamp_anchor': 'true'})
    assert s.chain.ko == 5e-3 and s.chain.n_vertices == 4 and s.chain.clamp_anchor is True
    with pytest.raises(ParameterError, match='expected int'):
        load('truss', {'n_vertices': '4.5'})


def test_schedule_validated():
    with pytest.raises(ParameterError, match=r'schedule\[0\].kick.vertex'):
        build('x', '', {'n_vertices': 4, 'duration': 1.0}, [{'t': 0.5, 'kick': {'vertex': 9}}])
    with pytest.raises(ParameterError, match=r'schedule\[0\].t'):
        build('x', '', {'n_vertices': 4, 'duration': 1.0}, [{'t': 5.0, 'set': {'ko': 1e-3}}])
