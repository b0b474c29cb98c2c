"""Our own launcher (there is no launch_ros wheel): one OS process per node, supervised.

* Each node is started with ``subprocess.Popen`` in its own session, with one log file per node
  (``LOG_DIR/<name>.log``), and ``PR_SET_PDEATHSIG`` so that it dies with the launcher even if the
  launcher itself is killed with SIGKILL: no process outlives the launcher.
* ``ready`` means the DDS graph shows every node (queried through a private rclpy context).
* SIGINT/SIGTERM received by the launcher (also while it waits for the graph) are forwarded to
  every node; after a grace period the rest get SIGTERM, then SIGKILL. ``run`` then returns
  128 + the signal, and ``interrupted_by`` names it.
* A node that exits while it should be running either is respawned (``respawn=True``), is let go
  (``required=False``: noted in ``events``, the others go on), or stops the whole group; the
  launcher then returns a non-zero exit code and names the node.
* ``ready`` can lag: a second launch from the same process has been seen to find its nodes on the
  graph only ~3 s after they were up (a fresh observer participant each launch). Whoever needs to
  act at a point of the run should watch the run itself (e.g. the bridge's "tick loop started").
* A node that crashes (SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL; not SIGKILL, SIGTERM or SIGINT,
  which are deliberate) *before the launch is ready* is started once more, noted in ``events``
  ("restarted ... at start-up"). Fast DDS 3.2 has been seen to segfault in its type-lookup thread while 23 processes discover each other on two cores (dmesg:
  ``dds.tls.replies ... segfault at 0``, about once in a few hundred start-ups). Until then the
  bridge is normally still waiting for every vertex before tick 0 (ready can lag, see below), so
  the restart leaves the run as it was. A second crash, a crash after ready, or an exit with an
  error code still stops the launch.
* A node marked ``main`` ends the run when it exits with code 0 (the bridge, when its scenario is
  done): the others are stopped and the launch succeeds.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

PR_SET_PDEATHSIG = 1
#: Signals of a crash (not of a deliberate kill: SIGKILL, SIGTERM and SIGINT are never restarted).
CRASH_SIGNALS = frozenset({signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE, signal.SIGILL})


def _die_with_parent() -> None:          # runs in the child between fork and exec
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass


@dataclass
class NodeSpec:
    name: str                      # fully qualified ROS node name, e.g. /chain/v03
    cmd: list[str]
    respawn: bool = False
    main: bool = False             # its clean exit ends the launch successfully
    required: bool = True          # False: its exit is recorded (events) and the launch goes on
    env: dict[str, str] = field(default_factory=dict)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM: a command stops, tidies up as on Ctrl-C (worker pools are
    terminated, launches stopped) and exits with 128 + the signal's number."""

    def __init__(self, signal_name: str = 'SIGINT'):
        super().__init__(signal_name)
        self.signal_name = signal_name


def signal_name(exc: KeyboardInterrupt) -> str:
    """The signal behind an interruption (a plain KeyboardInterrupt is Ctrl-C)."""
    return exc.signal_name if isinstance(exc, Interrupted) else 'SIGINT'


def signal_exit_code(name: str) -> int:
    """The shell's exit code for a command stopped by the signal ``name`` (SIGINT: 130, SIGTERM: 143)."""
    return 128 + signal.Signals[name].value


def worker_signals() -> None:
    """Pool workers (the sweep's and the report's) leave Ctrl-C to the command, which terminates them
    with SIGTERM; that must end a worker at once, not run the handler it inherited from ``cli.main``.
    So no worker prints a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LaunchError(RuntimeError):
    def __init__(self, message: str, node: str = '', code: int = 1):
        super().__init__(message)
        self.node = node
        self.code = code


@dataclass
class _Proc:
    spec: NodeSpec
    popen: subprocess.Popen
    log: Path
    respawns: int = 0
    reported: bool = False
    startup_restarts: int = 0


class Launcher:
    def __init__(self, specs: list[NodeSpec], log_dir: Path, graph_timeout: float = 60.0,
                 poll: float = 0.02, say: Callable[[str], None] | None = None):
        self.specs = specs
        self.log_dir = Path(log_dir)
        self.graph_timeout = graph_timeout
        self.poll = poll
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.procs: dict[str, _Proc] = {}
        self._signal: Optional[int] = None
        self.events: list[str] = []
        self.ready_time: Optional[float] = None
        self.failed_node = ''           # the node named by a failed launch

    # ------------------------------------------------------------ processes
    def _start(self, spec: NodeSpec, respawns: int = 0) -> _Proc:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = self.log_dir / (spec.name.strip('/').replace('/', '_') + '.log')
        fh = open(log, 'a')
        env = dict(os.environ)
        env.update(spec.env)
        p = subprocess.Popen(spec.cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                             start_new_session=True, preexec_fn=_die_with_parent)
        fh.close()
        proc = _Proc(spec, p, log, respawns)
        self.procs[spec.name] = proc
        return proc

    def last_log_line(self, name: str) -> str:
        """The last non-empty line a node wrote (how a node that failed said why), or ''."""
        pr = self.procs.get(name)
        if pr is None or not pr.log.is_file():
            return ''
        lines = [ln.strip() for ln in pr.log.read_text(errors='replace').splitlines() if ln.strip()]
        return lines[-1] if lines else ''

    def pids(self) -> dict[str, int]:
        return {name: pr.popen.pid for name, pr in self.procs.items()}

    def _signal_all(self, sig: int) -> None:
        for pr in self.procs.values():
            if pr.popen.poll() is None:
                try:
                    os.killpg(pr.popen.pid, sig)
                except ProcessLookupError:
                    pass

    def stop(self, grace: float = 1.0) -> None:
        """SIGINT everyone, then SIGTERM, then SIGKILL; reap every process. Stopped during start-up
        (before every node was on the graph), SIGTERM first: a process still importing ends quietly
        with it (Python's default action; a SIGINT there wrote a KeyboardInterrupt traceback into each
        node's log), and one that has started rclpy takes it as it takes SIGINT."""
        first = signal.SIGINT if self.ready_time is not None else signal.SIGTERM
        for sig, wait in ((first, grace), (signal.SIGTERM, 1.0), (signal.SIGKILL, 1.0)):
            self._signal_all(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(pr.popen.poll() is None for pr in self.procs.values()):
                time.sleep(0.02)
        for pr in self.procs.values():
            try:
                pr.popen.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass

    # ------------------------------------------------------------ graph
    def wait_for_graph(self, on_poll: Callable[['Launcher'], None] | None = None) -> bool:
        """Block until every node is on the DDS graph (or a node dies, the timeout passes or a signal
        comes: a launch stopped during start-up stops at once, not when the graph is complete).
        ``on_poll`` is called at every look (a run may be ticking already: its nodes found each other
        before this process found them all).

        Returns False when the main node already finished cleanly (a very short run) or a signal came.
        """
        import rclpy
        from rclpy.context import Context
        ctx = Context()
        rclpy.init(context=ctx, args=['--ros-args', '--disable-rosout-logs', '--log-level', 'error'])
        try:
            node = rclpy.create_node('oddchain_launcher', context=ctx, enable_rosout=False,
                                     start_parameter_services=False)
            want = {s.name for s in self.specs}
            deadline = time.monotonic() + self.graph_timeout
            while True:
                if self._signal is not None or self._check_children() is not None:
                    return False
                names = {(ns.rstrip('/') + '/' + n) if ns != '/' else '/' + n
                         for n, ns in node.get_node_names_and_namespaces()}
                missing = want - names
                if not missing:
                    break
                if time.monotonic() > deadline:
                    raise LaunchError(f'not on the DDS graph after {self.graph_timeout:.0f} s: '
                                      f'{", ".join(sorted(missing))}', node=sorted(missing)[0])
                if on_poll:
                    on_poll(self)
                time.sleep(0.05)
            node.destroy_node()
            return True
        finally:
            rclpy.try_shutdown(context=ctx)

    # ------------------------------------------------------------ supervision
    def _check_children(self) -> Optional[str]:
        """Respawn or fail on an unexpected exit; return the main node's name when it finished cleanly."""
        for name, pr in list(self.procs.items()):
            rc = pr.popen.poll()
            if rc is None:
                continue
            if pr.spec.main and rc == 0:      # finished its job (maybe before the graph poll saw everyone)
                return name
            if -rc in CRASH_SIGNALS and self.ready_time is None and self._signal is None and pr.startup_restarts == 0:
                self.events.append(f'restarted {name} at start-up ({_describe(rc)})')
                self.say(f'[launcher] {name} died with {_describe(rc)} before the launch was ready; '
                         f'starting it once more (log: {pr.log})')
                self._start(pr.spec, pr.respawns).startup_restarts = 1
                continue
            if pr.spec.respawn and self._signal is None:
                self.events.append(f'respawned {name} (exit {rc})')
                self.say(f'[launcher] {name} exited with {_describe(rc)}; respawning')
                self._start(pr.spec, pr.respawns + 1)
                continue
            if not pr.spec.required:
                if not pr.reported:
                    pr.reported = True
                    self.events.append(f'exited {name} ({_describe(rc)}); not required, the launch goes on')
                    self.say(f'[launcher] {name} exited with {_describe(rc)}; not required: going on')
                continue
            raise LaunchError(f'node {name} (pid {pr.popen.pid}) died with {_describe(rc)}; '
                              f'log: {pr.log}', node=name, code=3)
        return None

    def _on_signal(self, signum, _frame) -> None:
        self._signal = signum

    @property
    def interrupted_by(self) -> str:
        """The name of the signal that stopped the launch ('SIGINT', 'SIGTERM'), '' if none did."""
        return signal.Signals(self._signal).name if self._signal is not None else ''

    def run(self, on_ready: Callable[['Launcher'], None] | None = None,
            timeout: Optional[float] = None, on_start: Callable[['Launcher'], None] | None = None,
            on_poll: Callable[['Launcher'], None] | None = None) -> int:
        """Start, wait for the graph, supervise. Returns 0 when the main node finished cleanly.

        ``on_start`` is called once every process is started, ``on_ready`` once all are on the graph,
        ``on_poll`` at every look at the graph and then at the children (every ``poll`` s).
        """
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for spec in self.specs:
                self._start(spec)
            if on_start:
                on_start(self)
            if not self.wait_for_graph(on_poll) and self._signal is None:
                return 0
            if self._signal is None:
                self.ready_time = time.monotonic()
                self.say(f'[launcher] ready: {len(self.specs)} nodes on the DDS graph')
                if on_ready:
                    on_ready(self)
            t_end = None if timeout is None else time.monotonic() + timeout
            while True:
                if self._signal is not None:
                    self.say(f'[launcher] {self.interrupted_by} received'
                             f'{"" if self.ready_time else " during start-up"}: stopping {len(self.procs)} nodes')
                    return 128 + self._signal
                if self._check_children() is not None:
                    return 0
                if on_poll:
                    on_poll(self)
                if t_end is not None and time.monotonic() > t_end:
                    raise LaunchError(f'launch timed out after {timeout:.0f} s', code=4)
                time.sleep(self.poll)
        except LaunchError as exc:
            self.say(f'[launcher] error: {exc}')
            self.failed_node = exc.node
            return exc.code
        finally:
            self.stop()
            for s, h in old.items():
                signal.signal(s, h)


def _describe(rc: int) -> str:
    if rc < 0:
        try:
            return f'signal {signal.Signals(-rc).name}'
        except ValueError:
            return f'signal {-rc}'
    return f'exit code {rc}'
