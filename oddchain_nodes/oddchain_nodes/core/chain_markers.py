"""The chain drawn as visualization markers, for RViz2 and Foxglove (pure: no ROS, numpy only).

Why: a researcher who uses ROS 2 looks at a run in RViz2 or Foxglove. Those draw standard
``visualization_msgs/MarkerArray`` messages, not our ``oddchain_msgs/ChainState``; this module says
what to draw, the viz node (``viz_node.py``, live) and ``render OUT.mcap`` (offline, a recording
with the markers added) turn it into messages.

How the pieces fit: :func:`chain_markers` takes one state (vertex positions [m] in the table frame,
motor torques [N m]) and the run's :class:`Scene` (what does not change: tau_max, the ground line,
obstacles, which vertices have a motor, from the run's metadata by :func:`scene_from_metadata`) and
returns the markers as plain dicts with the field names of ``visualization_msgs/Marker``:

* ``bonds`` (id 0): LINE_STRIP through the vertices, 8 mm wide, grey;
* ``vertices`` (id 1): SPHERE_LIST, one 40 mm sphere per vertex, coloured by its motor's torque
  against tau_max: blue at -tau_max, light grey at 0, red at +tau_max (:func:`torque_colour`); a
  vertex without a motor (clamped, no hinge, disabled) dark grey;
* ``ground`` (id 2, only with ground contact): LINE_LIST along the ground line y = ground_y, 1 m
  either side of the chain;
* ``obstacles`` (ids 10 + k): one CYLINDER per obstacle circle (x, y, r), 10 mm high;
* ``label`` (id 3): TEXT_VIEW_FACING above the chain, the simulated time and tick.

The table frame is the markers' frame (x, y [m], z = 0: the table plane), so RViz2 needs no TF: its
fixed frame set to the markers' frame id (``map``, RViz2's default, unless told otherwise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

# visualization_msgs/Marker types and actions (the message's constants).
LINE_STRIP, LINE_LIST, SPHERE_LIST, CYLINDER, TEXT_VIEW_FACING = 4, 5, 7, 3, 9
ADD = 0

BOND_WIDTH_M = 0.008
VERTEX_DIAMETER_M = 0.04
GROUND_WIDTH_M = 0.004
OBSTACLE_HEIGHT_M = 0.01
LABEL_HEIGHT_M = 0.03
#: How far the ground line reaches beyond the chain on either side [m].
GROUND_REACH_M = 1.0

GREY = (0.8, 0.8, 0.8)
DARK = (0.3, 0.3, 0.3)
RED = (0.85, 0.1, 0.1)
BLUE = (0.1, 0.3, 0.85)


@dataclass
class Scene:
    """What the markers need beyond one state: the motors' saturation torque [N m] (the colour
    scale), the ground line's height [m] (None: no ground), obstacle circles (x, y, r) [m], and
    which vertices drive a motor (None: all)."""
    tau_max: float = 0.012
    ground_y: Optional[float] = None
    obstacles: list[tuple[float, float, float]] = field(default_factory=list)
    motors: Optional[list[bool]] = None


def scene_from_metadata(meta: dict[str, Any]) -> Scene:
    """The scene of a run from its metadata (``dds_run.run_metadata``: a recording's ``oddchain_run``
    record, or ``/oddchain/run_info``): its parameters rebuilt into the run's engine, which places
    the ground line of a standing chain (``ground_strain``) and knows the hinges. A run whose
    parameters do not make a scenario gives the default scene (no ground, every motor)."""
    from .local_run import running_motors
    from .recording_analysis import AnalysisError, engine_of
    try:
        scn, eng = engine_of(meta)
    except AnalysisError:
        return Scene()
    p = scn.chain
    running = set(running_motors(scn, eng.has_hinge))
    motors = [i in running for i in range(p.n_vertices)]
    return Scene(tau_max=float(p.tau_max), ground_y=float(eng.ground_y) if p.ground else None,
                 obstacles=[tuple(float(c) for c in ob) for ob in p.obstacles], motors=motors)


def torque_colour(tau: float, tau_max: float) -> tuple[float, float, float]:
    """Blue at -tau_max, light grey at 0, red at +tau_max (linear between, clipped beyond); a
    torque that is not finite, or a tau_max <= 0, gives the grey of zero."""
    if not (math.isfinite(tau) and tau_max > 0):
        return GREY
    c = max(-1.0, min(1.0, tau / tau_max))
    end = RED if c > 0 else BLUE
    a = abs(c)
    return tuple(g + a * (e - g) for g, e in zip(GREY, end))


def _colour(rgb: Sequence[float], alpha: float = 1.0) -> dict[str, float]:
    return {'r': float(rgb[0]), 'g': float(rgb[1]), 'b': float(rgb[2]), 'a': float(alpha)}


def _point(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {'x': float(x), 'y': float(y), 'z': float(z)}


def _marker(mid: int, ns: str, mtype: int, scale: tuple[float, float, float], rgb=GREY, **kw) -> dict[str, Any]:
    m = {'ns': ns, 'id': mid, 'type': mtype, 'action': ADD,
         'pose': {'position': _point(0, 0), 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
         'scale': {'x': scale[0], 'y': scale[1], 'z': scale[2]}, 'color': _colour(rgb),
         'points': [], 'colors': [], 'text': ''}
    m.update(kw)
    return m


def chain_markers(x: Sequence[float], y: Sequence[float], torques: Sequence[float], scene: Scene,
                  sim_time: float = 0.0, tick: int = 0) -> list[dict[str, Any]]:
    """The markers of one state (see the module's docstring). Positions that are not finite are
    left out of the bonds and vertices (a diverged state draws what is left)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    tq = np.asarray(torques, float)
    if x.shape != y.shape:
        raise ValueError(f'x has {x.size} positions and y {y.size}: a state has one of each per vertex')
    ok = np.isfinite(x) & np.isfinite(y)
    pts = [_point(a, b) for a, b in zip(x[ok], y[ok])]
    motors = scene.motors if scene.motors is not None and len(scene.motors) == x.size else [True] * x.size
    cols = []
    for i in np.flatnonzero(ok):
        has = motors[i] and i < tq.size
        cols.append(_colour(torque_colour(float(tq[i]), scene.tau_max) if has else DARK))
    out = [_marker(0, 'bonds', LINE_STRIP, (BOND_WIDTH_M, 0.0, 0.0), GREY, points=pts),
           _marker(1, 'vertices', SPHERE_LIST, (VERTEX_DIAMETER_M,) * 3, GREY, points=pts, colors=cols)]
    if scene.ground_y is not None:
        lo = float(np.min(x[ok])) if ok.any() else 0.0
        hi = float(np.max(x[ok])) if ok.any() else 0.0
        out.append(_marker(2, 'ground', LINE_LIST, (GROUND_WIDTH_M, 0.0, 0.0), DARK,
                           points=[_point(lo - GROUND_REACH_M, scene.ground_y),
                                   _point(hi + GROUND_REACH_M, scene.ground_y)]))
    top = float(np.max(y[ok])) if ok.any() else 0.0
    cx = float(np.mean(x[ok])) if ok.any() else 0.0
    label = _marker(3, 'label', TEXT_VIEW_FACING, (0.0, 0.0, LABEL_HEIGHT_M), GREY,
                    text=f't = {sim_time:.2f} s   tick {int(tick)}')
    label['pose']['position'] = _point(cx, top + 0.08)
    out.append(label)
    for k, (ox, oy, r) in enumerate(scene.obstacles):
        ob = _marker(10 + k, 'obstacles', CYLINDER, (2 * r, 2 * r, OBSTACLE_HEIGHT_M), DARK)
        ob['pose']['position'] = _point(ox, oy)
        out.append(ob)
    return out
