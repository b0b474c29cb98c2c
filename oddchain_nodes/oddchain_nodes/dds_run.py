"""A scenario on the distributed emulation: the bridge plus one process per vertex, over DDS.

Builds the node specs from the scenario, launches them with :class:`Launcher`, and reads back the
bridge's result (JSON summary + npz trajectory). Used by ``oddchain run --transport dds``, the
tests and the benchmarks.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional

from .core.scenario import Scenario
from .launcher import Launcher, NodeSpec

PY = sys.executable


def vertex_specs(scn: Scenario, clock: str, respawn: Optional[bool] = None) -> list[NodeSpec]:
    from sim_bridge.physics import ChainEngine
    eng = ChainEngine(scn.chain)
    hinged = [bool(h) for h in eng.has_hinge]
    p = scn.chain
    specs = []
    for i in range(p.n_vertices):
        nbs = [j for j in (i - 1, i + 1) if 0 <= j < p.n_vertices and hinged[j]] or [-2]
        enabled = hinged[i] and i not in scn.run['disabled_vertices']
        args = {'index': i, 'n_vertices': p.n_vertices, 'ko': float(p.ko), 'tau_max': float(p.tau_max),
                'digital_stiffness': float(p.digital_stiffness), 'enabled': enabled, 'has_hinge': hinged[i],
                'control_rate': 1.0 / p.control_period, 'theta0': float(p.theta0), 'clock': clock}
        cmd = [PY, '-m', 'oddchain_nodes.vertex_node', '--ros-args', '-r', f'__node:=v{i:02d}',
               '-r', '__ns:=/chain']
        for k, v in args.items():
            cmd += ['-p', f'{k}:={_ros_value(v)}']
        cmd += ['-p', 'neighbors:=[' + ','.join(str(j) for j in nbs) + ']']
        specs.append(NodeSpec(f'/chain/v{i:02d}', cmd,
                              respawn=scn.run['respawn'] if respawn is None else respawn))
    return specs


def bridge_spec(scn: Scenario, overrides: dict[str, Any], clock: str, result_path: Path) -> NodeSpec:
    # --set values travel in a file: a JSON string is not a valid --ros-args parameter value.
    ov = result_path.with_name('overrides.json')
    ov.write_text(json.dumps(overrides))
    cmd = [PY, '-m', 'sim_bridge.bridge_node', '--ros-args', '-p', f'scenario:={scn.source or scn.name}',
           '-p', f'overrides_file:={ov}', '-p', f'clock:={clock}',
           '-p', f'result_path:={result_path}']
    return NodeSpec('/chain/bridge', cmd, main=True)


def _ros_value(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else '0.0'
    return str(v)


def run_dds(scn: Scenario, overrides: dict[str, Any], clock: str = 'lockstep', log_dir: Optional[Path] = None,
            extra_specs: list[NodeSpec] | None = None, on_ready: Callable[[Launcher], None] | None = None,
            timeout: Optional[float] = None, say: Callable[[str], None] | None = None) -> dict:
    """Run a scenario over DDS; returns the bridge's summary plus ``processes`` and launcher facts."""
    work = Path(tempfile.mkdtemp(prefix='oddchain-run-'))
    log_dir = Path(log_dir) if log_dir else work / 'logs'
    result = work / 'result.json'
    specs = [bridge_spec(scn, overrides, clock, result)] + vertex_specs(scn, clock) + list(extra_specs or [])
    launcher = Launcher(specs, log_dir, say=say)
    rc = launcher.run(on_ready=on_ready, timeout=timeout)
    out: dict[str, Any] = {}
    if result.is_file():
        out = json.loads(result.read_text())
        out['trajectory_npz'] = str(result) + '.npz'
    out['processes'] = len(specs)
    out['pids'] = launcher.pids()
    out['launcher_exit_code'] = rc
    out['launcher_events'] = launcher.events
    out['log_dir'] = str(log_dir)
    if rc != 0:
        out['error'] = out.get('error') or f'launch failed (exit {rc}); node: {launcher.failed_node}'
        out['failed_node'] = launcher.failed_node
    return out
