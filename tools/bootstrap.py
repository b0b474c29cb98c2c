#!/usr/bin/env python3
"""Set up everything oddchain needs, from a fresh clone, idempotently.

Called by every make target and by ./oddchain (with the system python, before .venv exists):

1. check the system tools (cmake, a C and a C++ compiler, make): one line naming what to install;
2. create .venv with the chosen interpreter (PYTHON, default python3; CPython 3.11-3.13);
3. install the pinned requirements.txt (ROS 2 wheels from the package index and the rest) with uv
   (pinned, itself pip-installed into .venv), or with pip where uv does not install
   (`ODDCHAIN_BOOTSTRAP_PIP=1` forces pip);
4. rewrite the wheel builder's paths (/opt/python/cp3XX-cp3XX/...) that the ROS wheels' exported
   CMake files name, to this interpreter's include dir and numpy's include dir;
5. colcon build the workspace ros_ws/ (packages oddchain_msgs, sim_bridge, oddchain_nodes) with
   --symlink-install, so Python edits need no rebuild;
6. compile the numba physics kernels into numba's cache (sim_bridge/physics/kernels.py), in a
   second process while colcon builds;
7. write stamps: a second run with nothing changed only hashes a few files and returns (< 5 s).

Each stage has its own stamp keyed by the hash of what it depends on, so editing a .msg file
rebuilds the workspace without reinstalling the wheels.
"""
from __future__ import annotations

import glob
import hashlib
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / '.venv'
STAMPS = ROOT / '.stamps'
WS = ROOT / 'ros_ws'
PACKAGES = ['oddchain_msgs', 'sim_bridge', 'oddchain_nodes']
SUPPORTED = ((3, 11), (3, 12), (3, 13))


class BootstrapError(RuntimeError):
    """A set-up step failed; the message is the one line shown to the user."""


def _say(msg: str) -> None:
    print(f'[bootstrap] {msg}', file=sys.stderr, flush=True)


def _hash_files(paths: list[Path], extra: str = '') -> str:
    h = hashlib.sha256(extra.encode())
    for p in sorted(paths):
        h.update(str(p.relative_to(ROOT)).encode())
        h.update(p.read_bytes() if p.is_file() else b'<missing>')
    return h.hexdigest()


def _stamp_ok(name: str, key: str) -> bool:
    f = STAMPS / name
    return f.is_file() and f.read_text().strip() == key


def _write_stamp(name: str, key: str) -> None:
    STAMPS.mkdir(exist_ok=True)
    (STAMPS / name).write_text(key + '\n')


def check_system_tools() -> None:
    missing = [t for t in ('cmake', 'make') if shutil.which(t) is None]
    if not (shutil.which('cc') or shutil.which('gcc')):
        missing.append('a C compiler (gcc)')
    if not (shutil.which('c++') or shutil.which('g++')):
        missing.append('a C++ compiler (g++)')
    if missing:
        raise BootstrapError(
            'missing system tools: ' + ', '.join(missing)
            + ' -- install them, e.g. `apt-get install cmake make gcc g++`')


def _python() -> tuple[str, str]:
    """PYTHON (default python3) and its version 'major.minor'. Asked of PYTHON itself in a subprocess,
    unless it is the interpreter running this (every command runs bootstrap, so this saves one start
    of it: ~0.1 s, more through a pyenv shim)."""
    exe = os.environ.get('PYTHON', 'python3')
    path = shutil.which(exe) or exe
    if os.path.realpath(path) == os.path.realpath(sys.executable):
        major, minor, impl = sys.version_info[0], sys.version_info[1], sys.implementation.name
    else:
        try:
            out = subprocess.run([path, '-c', 'import sys; print(sys.version_info[0], sys.version_info[1],'
                                  ' sys.implementation.name)'], capture_output=True, text=True, check=True)
        except (OSError, subprocess.CalledProcessError):
            raise BootstrapError(f'PYTHON={exe} cannot be run; set PYTHON to a CPython 3.11, 3.12 or 3.13')
        major, minor, impl = out.stdout.split()
    if impl != 'cpython' or (int(major), int(minor)) not in SUPPORTED:
        raise BootstrapError(f'PYTHON={exe} is {impl} {major}.{minor}; oddchain needs CPython 3.11, 3.12 or 3.13'
                             ' (set PYTHON=python3.12, for example)')
    return path, f'{int(major)}.{int(minor)}'


def _venv_python() -> Path:
    return VENV / 'bin' / 'python'


def _venv_version() -> str | None:
    cfg = VENV / 'pyvenv.cfg'
    if not cfg.is_file() or not _venv_python().exists():
        return None
    for line in cfg.read_text().splitlines():
        if line.startswith('version'):
            return '.'.join(line.split('=')[1].strip().split('.')[:2])
    return None


def ensure_venv(python: str, want: str) -> None:
    """A .venv of ``python``, whose version is ``want`` ('major.minor'): kept if it has that version."""
    have = _venv_version()
    if have == want:
        return
    if have is not None:
        _say(f'.venv is Python {have}, PYTHON is {want}: recreating it')
        shutil.rmtree(VENV)
        shutil.rmtree(STAMPS, ignore_errors=True)
    _say(f'creating .venv with {python} ({want})')
    subprocess.run([python, '-m', 'venv', str(VENV)], check=True)


def _run_logged(cmd: list[str], log: Path, env: dict | None = None, cwd: Path | None = None,
                what: str = '') -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with open(log, 'w') as fh:
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=cwd).returncode
    if rc != 0:
        tail = log.read_text(errors='replace').splitlines()[-25:]
        sys.stderr.write('\n'.join(tail) + '\n')
        raise BootstrapError(f'{what} failed (exit {rc}); full log: {log}')
    _say(f'{what} done in {time.monotonic() - t0:.0f} s')


#: uv installs the pinned wheels ~5x faster than pip (2026-12-17, cold cache, 2 cores: 20 s against
#: 71 s, bytecode compiled by both); pip is the fallback where no uv wheel installs.
UV_VERSION = '0.13.15'


def _install_with_uv() -> bool:
    uv = VENV / 'bin' / 'uv'
    if not uv.is_file():
        rc = subprocess.run([str(_venv_python()), '-m', 'pip', 'install', '--disable-pip-version-check', '-q',
                             f'uv=={UV_VERSION}'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
        if rc != 0 or not uv.is_file():
            _say('uv did not install; pip installs the requirements instead')
            return False
    try:
        # --link-mode copy: uv hard-links from its cache by default, and rewrite_cmake_paths would then
        # rewrite the cache's own files (seen: a second clone found nothing to rewrite)
        _run_logged([str(uv), 'pip', 'install', '--python', str(_venv_python()), '--compile-bytecode',
                     '--link-mode', 'copy', '-q',
                     '-r', str(ROOT / 'requirements.txt')], STAMPS / 'pip.log',
                    what='uv pip install -r requirements.txt')
    except BootstrapError as exc:
        _say(f'{exc}; pip installs the requirements instead')
        return False
    return True


def ensure_requirements() -> None:
    key = _hash_files([ROOT / 'requirements.txt'], extra=str(_venv_version()))
    if _stamp_ok('requirements', key):
        return
    _say('installing pinned requirements into .venv (first run: ~20 s with uv, ~70 s with pip)')
    if os.environ.get('ODDCHAIN_BOOTSTRAP_PIP') or not _install_with_uv():
        _run_logged([str(_venv_python()), '-m', 'pip', 'install', '--disable-pip-version-check', '-q',
                     '-r', str(ROOT / 'requirements.txt')], STAMPS / 'pip.log',
                    what='pip install -r requirements.txt')
    rewrite_cmake_paths()
    _write_stamp('requirements', key)


# The ROS wheels were built under manylinux at /opt/python/cp3XX-cp3XX; their exported CMake
# targets name that interpreter's include dir and its numpy include dir.
_BUILDER_NUMPY = re.compile(r'/opt/python/cp3\d+-cp3\d+t?/lib/python3\.\d+t?/site-packages/numpy/_?core/include')
_BUILDER_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+t?/include/python3\.\d+t?')


def rewrite_cmake_paths() -> int:
    out = subprocess.run([str(_venv_python()), '-c',
                          'import sysconfig, numpy; print(sysconfig.get_paths()["include"]); '
                          'print(numpy.get_include())'], capture_output=True, text=True, check=True)
    py_inc, np_inc = out.stdout.split()
    changed = 0
    for f in glob.glob(str(VENV / 'share' / '*' / 'cmake' / '*.cmake')):
        text = Path(f).read_text()
        if '/opt/python/' not in text:
            continue
        new = _BUILDER_INCLUDE.sub(py_inc, _BUILDER_NUMPY.sub(np_inc, text))
        if new != text:
            tmp = Path(f + '.oddchain-tmp')
            tmp.write_text(new)
            os.replace(tmp, f)          # a new file: a hard link to an installer's cache stays as it was
            changed += 1
    _say(f'rewrote wheel-builder paths in {changed} CMake files')
    return changed


def _workspace_inputs() -> list[Path]:
    files: list[Path] = []
    for pkg in PACKAGES:
        base = ROOT / pkg
        for pattern in ('package.xml', 'CMakeLists.txt', 'setup.py', 'setup.cfg', 'msg/*.msg', 'srv/*.srv',
                        'resource/*'):
            files += [Path(p) for p in glob.glob(str(base / pattern))]
    return files


def build_env() -> dict:
    env = dict(os.environ)
    prefix = str(VENV)
    env['VIRTUAL_ENV'] = prefix
    env['PATH'] = f'{VENV / "bin"}:{env.get("PATH", "")}'
    env['AMENT_PREFIX_PATH'] = prefix
    env['CMAKE_PREFIX_PATH'] = prefix
    env.pop('PYTHONPATH', None)
    return env


def ensure_workspace() -> None:
    # The symlink install links each package directory, so Python edits and new modules need no
    # rebuild; interfaces, manifests and setup files do.
    req = (STAMPS / 'requirements').read_text() if (STAMPS / 'requirements').exists() else ''
    key = _hash_files(_workspace_inputs(), extra=req)
    if _stamp_ok('workspace', key) and (WS / 'install' / 'local_setup.bash').is_file():
        return
    _say('building the colcon workspace ros_ws/ (oddchain_msgs, sim_bridge, oddchain_nodes)')
    cmd = [str(VENV / 'bin' / 'colcon'), 'build', '--symlink-install',
           '--base-paths', *[str(ROOT / p) for p in PACKAGES],
           '--event-handlers', 'console_direct-',
           '--cmake-args', f'-DPython3_EXECUTABLE={_venv_python()}', '-DBUILD_TESTING=OFF',
           '-DCMAKE_BUILD_TYPE=Release']
    _run_logged(cmd, WS / 'log' / 'bootstrap-build.log', env=build_env(), cwd=WS, what='colcon build')
    _write_stamp('workspace', key)


@dataclass
class _Kernels:
    proc: subprocess.Popen
    key: str
    log: Path
    t0: float


def start_kernels() -> _Kernels | None:
    """Start compiling the numba physics kernels (~30 s on 2 cores) into numba's cache beside the
    module; without this, the first bridge or local run of a fresh clone would pay it inside its
    first tick. The physics imports no ROS and the workspace installs sim_bridge in develop mode
    (an egg-link to this source tree), so the compilation needs only the source on PYTHONPATH and
    runs while colcon builds the interfaces. `finish_kernels` waits for it."""
    src = ROOT / 'sim_bridge' / 'sim_bridge' / 'physics' / 'kernels.py'
    req = (STAMPS / 'requirements').read_text() if (STAMPS / 'requirements').exists() else ''
    key = _hash_files([src], extra=req)
    if _stamp_ok('kernels', key):
        return None
    _say('compiling the physics kernels (numba, once; beside the workspace build)')
    code = ('from sim_bridge.physics import ChainEngine, ChainParams\n'
            'ChainEngine(ChainParams(n_vertices=4, left_end="clamped", right_end="clamped", clamp_anchor=True, '
            'strain=0.04), backend="numba")\n')
    env = build_env()
    env['PYTHONPATH'] = str(ROOT / 'sim_bridge')
    log = WS / 'log' / 'bootstrap-kernels.log'
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, 'w') as fh:
        proc = subprocess.Popen([str(_venv_python()), '-c', code], stdout=fh, stderr=subprocess.STDOUT,
                                env=env, cwd=ROOT)
    return _Kernels(proc, key, log, time.monotonic())


def finish_kernels(kernels: _Kernels | None) -> None:
    if kernels is None:
        return
    rc = kernels.proc.wait()
    if rc != 0:
        tail = kernels.log.read_text(errors='replace').splitlines()[-25:]
        sys.stderr.write('\n'.join(tail) + '\n')
        raise BootstrapError(f'kernel compilation failed (exit {rc}); full log: {kernels.log}')
    _say(f'kernel compilation done in {time.monotonic() - kernels.t0:.0f} s')
    _write_stamp('kernels', kernels.key)


def main() -> int:
    t0 = time.monotonic()
    try:
        check_system_tools()
        ensure_venv(*_python())
        ensure_requirements()
        kernels = start_kernels()
        try:
            ensure_workspace()
        except BaseException:
            if kernels is not None:
                kernels.proc.kill()
                kernels.proc.wait()
            raise
        finish_kernels(kernels)
    except BootstrapError as exc:
        print(f'oddchain bootstrap: {exc}', file=sys.stderr)
        return 1
    except subprocess.CalledProcessError as exc:
        print(f'oddchain bootstrap: command failed: {" ".join(map(str, exc.cmd))}', file=sys.stderr)
        return 1
    if os.environ.get('ODDCHAIN_BOOTSTRAP_VERBOSE'):
        _say(f'ready in {time.monotonic() - t0:.2f} s')
    return 0


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:        # a stage not finished keeps its old stamp: the next run redoes it
        print('\noddchain bootstrap: interrupted (SIGINT)', file=sys.stderr)
        sys.exit(130)
