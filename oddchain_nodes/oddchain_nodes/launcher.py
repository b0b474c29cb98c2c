"""Our own launcher (there is no launch_ros wheel): one OS process per node, supervised.

* Each node is started with ``subprocess.Popen`` in its own session, with one log file per node
  (``LOG_DIR/<name>.log``), and ``PR_SET_PDEATHSIG`` so that it dies with the launcher even if the
  launcher itself is killed with SIGKILL: no process outlives the launcher.
* ``ready`` means the DDS graph shows every node, as a probe process sees it
  (:mod:`oddchain_nodes.graph_probe`, started before the nodes and ended after them, with the launch):
  the launcher's own process makes no DDS participant, since destroying one while a run's
  processes discover one another once hung the launcher for good.
* SIGINT/SIGTERM received by the launcher (also while it waits for the graph) are forwarded to
  every node; after a grace period the rest get SIGTERM, then SIGKILL (each named in ``events``
  with how long it had been running since the first signal). Before its SIGTERM, a node that takes
  ``STACKS_SIGNAL`` (:func:`stacks_on_signal`: our nodes and recorder) gets it and writes every
  thread's stack to its log, so that a node stuck in its stop shows where (a run judged stuck while
  it goes, ``dds_run``'s stall watch, asks every node at once: :meth:`Launcher.ask_everyone_for_stacks`). ``run`` then returns
  128 + the signal, and ``interrupted_by`` names it. A node of ours ends ~0.25 s after a SIGINT
  here, a recorder ~0.5 s (:func:`end_process`); the bridge and the recorder write their files first. After a node
  died, the rest get SIGKILL 1 s after the SIGINT (``FAILED_STOP_GRACE_S``), as after any failure
  that names a node.
* Otherwise a launch that was ready (or whose main node finished) stops in stages
  (``NodeSpec.stop_stage``): a run's tracker gets its signal once the bridge, the vertices and the
  camera have ended, its recorder once the tracker has: each still reads what the others publish
  until they end. Measured (2026-12-24, realtime truss runs of 4 s with ``--record``, from the
  bridge's exit to the launcher's return, alternating with a stop of every node at once): 0.65-0.71 s
  against 0.48-0.50 s; with the camera 1.38-1.59 s against 0.80-1.09 s. Before :func:`end_process`
  (nodes ending in ~0.7 s) the recording held all 200 of the tracker's markers in 9 of 9 camera
  runs against 8 of 9 stopped at once (one held 183: its recorder had ended while the tracker
  still worked off its queue).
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
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

PR_SET_PDEATHSIG = 1
#: [s] how long a node has to end after the first signal of a stop before SIGTERM (then SIGKILL 1 s
#: later). Measured on an idle machine (2026-12-24, a realtime truss stopped with Ctrl-C): every node
#: ended 0.71-0.76 s after the SIGINT, 0.97-1.05 s with a recorder, against a grace of 1 s, which a
#: loaded machine overran (SIGTERM changes nothing for an rclpy node that took the SIGINT, so what
#: it had left of its exit was killed 1 s later). Since :func:`end_process`: 0.24-0.27 s, the
#: recorder 0.53 s.
STOP_GRACE_S = 3.0
#: [s] the graph probe has to end after its SIGTERM (it destroys its participant: ~0.1 s), then
#: SIGKILL (named in ``events``: stuck in its participant's destruction). Its stderr: PROBE_ERR.
PROBE_END_S = 1.0
PROBE_ERR = 'graph_probe.stderr'
#: [s] the grace of a stop after a node of the run died (a failed launch), then SIGKILL at once: the
#: launcher is to exit within 2 s of the death (issue 2). The others then often cannot end in time:
#: a process killed while it held the lock of its own SHM port holds up every process that sends to
#: it for ``dds_profile.SHM_LOCK_TIMEOUT_S`` (1 s) a message, and a DDS participant's teardown sends
#: it its goodbyes. Measured (2026-12-24, a lockstep truss, /chain/v02 killed with SIGKILL, 40 runs):
#: the others ended 0.2-0.6 s after it in 38, the bridge 2.32 s after it in one and /chain/v03 2.01 s
#: in another. The bridge has written its result by then (~20 ms after its tick loop ended).
FAILED_STOP_GRACE_S = 1.0
#: Signals of a crash (not of a deliberate kill: SIGKILL, SIGTERM and SIGINT are never restarted).
CRASH_SIGNALS = frozenset({signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE, signal.SIGILL})


#: [s] how long a process of ours may take to destroy its DDS participant (the destruction of its
#: last node, rclpy's shutdown) before it exits anyway (:func:`teardown_limit`). Normally ~0.1 s.
TEARDOWN_LIMIT_S = 10.0


@contextmanager
def teardown_limit(limit: float = TEARDOWN_LIMIT_S):
    """A block that destroys DDS entities (a node, rclpy's context) and must not hang the process for
    good: still in it ``limit`` s later, the process writes every thread's Python stack to stderr
    (after "Timeout (0:00:10)!") and exits with status 1 (``faulthandler.dump_traceback_later``: a
    thread of C that needs no GIL, which a stuck rclpy call may hold). Fast DDS can deadlock while a
    participant is destroyed during discovery: a CI run (2026-12-24) hung for good in the launcher's
    own participant, a make test (2026-12-25) in ``oddchain kick``'s, each with the main thread in
    ``rcl_node_fini`` -> ``DomainParticipant::set_listener`` and a receive thread waiting for the
    same lock in a discovery callback (``on_reader_discovery``, ``on_writer_discovery``). Such a
    process leaves its shared-memory files behind (``oddchain clean-shm``; a run removes the stale ones).
    Blocks are not to be nested (one process-wide watch: the inner's end disarms the outer)."""
    import faulthandler
    try:
        err = sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):        # a stderr replaced by one with no file (a test's)
        err = 2
    faulthandler.dump_traceback_later(limit, exit=True, file=err)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def end_process() -> None:
    """The last step of a process of ours (a node, once its node is destroyed and rclpy shut down; the
    ``oddchain`` command, :func:`cli.console_main`): where rclpy is loaded, destroy its default
    context now (a node's DDS participant leaves: it tells the others and removes its shared-memory
    files); then leave every object there is to the exit as it is (``gc.freeze``). The interpreter's
    last garbage collection walks the whole heap (numba's dispatchers, a bridge's recorded run), and
    that was most of the time a process took to end: a realtime truss's five nodes ended 0.62-0.65 s
    after a SIGINT, 0.24-0.27 s with this, a recorder 0.53 s instead of ~1.0 s (2026-12-24; /dev/shm as
    clean after; a command's figures at :func:`cli.console_main`). Our files are written and closed before this point.
    rclpy is not imported here: a local command must not load it for this. Any interrupt the process
    took has been handled by now (or is still on its way out, and ends it as it should): the status
    is ours (:func:`forget_interrupt`)."""
    import gc
    forget_interrupt()
    rclpy = sys.modules.get('rclpy')
    if rclpy is not None:
        try:
            with teardown_limit():
                rclpy.get_default_context().destroy()
        except Exception as exc:   # it runs in a finally: the process's own error, if any, is the one to see
            print(f'{Path(sys.argv[0]).stem}: the rclpy context was left to the exit ({type(exc).__name__}: {exc})',
                  file=sys.stderr, flush=True)
    gc.freeze()


#: The signal on which a process of ours writes every thread's Python stack to stderr (its log) and
#: goes on (:func:`stacks_on_signal`): the launcher sends it to a node still running a grace after
#: the SIGINT of a stop. A CI run (2026-12-24) had a realtime bridge write no result after a Ctrl-C,
#: its log ending at its last kick, and nothing said where it was.
STACKS_SIGNAL = signal.SIGUSR1


def stacks_on_signal() -> None:
    """Write every thread's stack to stderr on STACKS_SIGNAL (``faulthandler``), in a node's process."""
    import faulthandler
    faulthandler.register(STACKS_SIGNAL, file=sys.stderr, all_threads=True)


def catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (its SigCgt mask in /proc); False if gone."""
    try:
        with open(f'/proc/{pid}/status') as f:
            mask = next(line.split()[1] for line in f if line.startswith('SigCgt:'))
    except (OSError, StopIteration):
        return False
    return bool(int(mask, 16) >> (sig - 1) & 1)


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
    stop_stage: int = 0            # a stop signals the stages in turn, each once the one before has ended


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


def forget_interrupt() -> None:
    """Call once a KeyboardInterrupt has been handled and the process is to end with a status of ours.

    A KeyboardInterrupt that passed through an ``eval`` or ``exec`` of a string on its way to our
    handler (namedtuple's, a library's generated code, during the ~0.5 s of imports of a command)
    leaves CPython's flag "Ctrl-C not handled" set (pythonrun.c, ``run_eval_code_obj``). A program
    run with ``python -m`` (``./oddchain``) then ends itself with SIGINT after its exit, whatever
    status we gave (a script's ``sys.exit`` ends it before the flag is looked at): ``oddchain run``
    interrupted 0.6 s after its start said so in one line and ended with -SIGINT in 5 of 6 tries
    (2026-12-25). Each such eval clears the flag as it starts; this one is that eval. Every process
    of ours ends through :func:`end_process`, which calls it (nodes run with ``python -m`` too); an
    interrupt still unhandled when the program ends sets the flag again there, and ends it with
    SIGINT as before. ``__main__`` does the same for a command interrupted before ``cli`` is loaded."""
    eval('0')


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
        self._probe: Optional[subprocess.Popen] = None       # the graph probe (graph_probe.py)
        self._probe_buf = b''                                # what it wrote that is not a whole line yet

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

    @property
    def probe_pid(self) -> int:
        """The graph probe's pid while the launch has one (:meth:`start_probe`), else 0."""
        return self._probe.pid if self._probe is not None else 0

    def stop(self, grace: float = STOP_GRACE_S) -> None:
        """SIGINT everyone, then SIGTERM, then SIGKILL; reap every process. Stopped during start-up
        (before every node was on the graph), SIGTERM first: a process still importing ends quietly
        with it (Python's default action; a SIGINT there wrote a KeyboardInterrupt traceback into each
        node's log), and one that has started rclpy takes it as it takes SIGINT. A failed launch
        (``failed_node``: a node died, or never came onto the graph): SIGKILL right after
        ``FAILED_STOP_GRACE_S`` instead.

        Otherwise a launch that was ready, or whose main node finished, stops by ``stop_stage``:
        each stage is signalled once every node of the stages before has ended (each with its own
        ladder), so that what those publish until they end still has its readers: the tracker works
        off its queue of frames while the camera ends, and the recorder, last, gets the tracker's
        last markers (measured: the module's note). A failed launch and one stopped during start-up
        stop all at once.

        A node still running a grace after the first signal (a stop that is not a failed launch's,
        during start-up too) gets STACKS_SIGNAL just before its next one and writes its stacks."""
        probe_stopped = self._stop_probe()         # it ends while the nodes do
        first = signal.SIGINT if self.ready_time is not None else signal.SIGTERM
        failed = bool(self.failed_node)
        staged = self.ready_time is not None or any(pr.spec.main and pr.popen.poll() == 0
                                                    for pr in self.procs.values())
        ladder = (((first, FAILED_STOP_GRACE_S), (signal.SIGKILL, 1.0)) if failed else
                  ((first, grace), (signal.SIGTERM, 1.0), (signal.SIGKILL, 1.0)))
        procs = list(self.procs.items())
        stages = ([procs] if failed or not staged else
                  [[(n, pr) for n, pr in procs if pr.spec.stop_stage == k]
                   for k in sorted({pr.spec.stop_stage for _n, pr in procs})])
        for stage in stages:
            t0 = time.monotonic()
            for step, (sig, wait) in enumerate(ladder):
                running = [(name, pr) for name, pr in stage if pr.popen.poll() is None]
                if not running:
                    break
                for name, pr in running:
                    if step == 1 and not failed:      # (a start-up stop's second SIGTERM too: it had none)
                        self._ask_for_stacks(name, pr)                # where it is stuck, into its log
                    if step > 0:          # who did not end by now gets the next signal: said in events
                        self.events.append(f'{signal.Signals(sig).name} to {name}: still running '
                                           f'{time.monotonic() - t0:.1f} s after {first.name}')
                    try:
                        os.killpg(pr.popen.pid, sig)
                    except ProcessLookupError:
                        pass
                deadline = time.monotonic() + wait
                while time.monotonic() < deadline and any(pr.popen.poll() is None for _n, pr in running):
                    time.sleep(0.02)
        for pr in self.procs.values():
            try:
                pr.popen.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass
        self._reap_probe(probe_stopped)

    def _ask_for_stacks(self, name: str, pr: _Proc) -> bool:
        """STACKS_SIGNAL to a running node that takes it (named in ``events``); whether it was sent."""
        if pr.popen.poll() is not None or not catches(pr.popen.pid, STACKS_SIGNAL):
            return False
        try:
            os.kill(pr.popen.pid, STACKS_SIGNAL)
        except ProcessLookupError:
            return False
        self.events.append(f'{STACKS_SIGNAL.name} to {name}: its threads\' stacks are in its log')
        return True

    def ask_everyone_for_stacks(self, settle: float = 0.5) -> list[str]:
        """Every running node that takes STACKS_SIGNAL writes its threads' stacks to its log (a run
        judged stuck, before it is stopped); waits ``settle`` s for the writes. Returns their names."""
        asked = [name for name, pr in self.procs.items() if self._ask_for_stacks(name, pr)]
        if asked:
            time.sleep(settle)
        return asked

    # ------------------------------------------------------------ graph
    def wait_for_graph(self, on_poll: Callable[['Launcher'], None] | None = None) -> bool:
        """Block until every node is on the DDS graph (or a node dies, the timeout passes or a signal
        comes: a launch stopped during start-up stops at once, not when the graph is complete).
        ``on_poll`` is called at every look (a run may be ticking already: its nodes found each other
        before this process found them all).

        Returns False when the main node already finished cleanly (a very short run) or a signal came.
        The graph is the probe's (:meth:`start_probe`, which ``run`` calls before it starts the nodes).
        """
        missing = sorted(s.name for s in self.specs)
        deadline = time.monotonic() + self.graph_timeout
        while True:
            if self._signal is not None or self._check_children() is not None:
                return False
            for word, *names in self._probe_says('the graph was complete'):
                if word == 'ready':
                    return True
                if word == 'missing':
                    missing = names
            if time.monotonic() > deadline:
                raise LaunchError(f'not on the DDS graph after {self.graph_timeout:.0f} s: '
                                  f'{", ".join(missing)}', node=missing[0] if missing else '')
            if on_poll:
                on_poll(self)
            time.sleep(0.05)

    def start_probe(self) -> None:
        """Start the graph probe for this launch's nodes (its stderr: ``PROBE_ERR`` in the log dir)
        and wait until its participant is made (``up``: ~0.3-0.4 s here), so that the nodes find it
        as they start, not in the middle of a run that may be ticking already (a realtime camera run
        lost up to 240 ms of frames in a snap, and a tracked marker with them, in 5 of 50 runs with a
        probe that was not waited for, 0 of 50 with this wait, 0 of 36 with the launcher's own
        participant; 2026-12-25).
        It lives as long as the launch: :meth:`stop` ends it."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        with open(self.log_dir / PROBE_ERR, 'a') as err:
            self._probe = subprocess.Popen([sys.executable, '-m', 'oddchain_nodes.graph_probe',
                                            *sorted(s.name for s in self.specs)],
                                           stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL,
                                           start_new_session=True, preexec_fn=_die_with_parent)
        os.set_blocking(self._probe.stdout.fileno(), False)
        self._probe_buf = b''
        deadline = time.monotonic() + self.graph_timeout
        while self._signal is None:
            if any(word == 'up' for word, *_names in self._probe_says('its participant was made')):
                return
            if time.monotonic() > deadline:
                raise LaunchError(f'the graph probe (oddchain_nodes.graph_probe) made no participant in '
                                  f'{self.graph_timeout:.0f} s; its stderr: {self.log_dir / PROBE_ERR}')
            time.sleep(0.01)

    def _probe_says(self, before: str) -> list[list[str]]:
        """The whole lines the probe wrote since the last look, as words (an empty line: ['']); a
        LaunchError if it has exited (before ``before``)."""
        try:
            self._probe_buf += os.read(self._probe.stdout.fileno(), 65536)
        except BlockingIOError:
            pass
        *lines, self._probe_buf = self._probe_buf.split(b'\n')
        if not lines and self._probe.poll() is not None:
            raise LaunchError(f'the graph probe (oddchain_nodes.graph_probe) exited with '
                              f'{_describe(self._probe.returncode)} before {before}; its stderr: {self.log_dir / PROBE_ERR}')
        return [line.decode(errors='replace').split() or [''] for line in lines]

    def _stop_probe(self) -> float:
        """SIGTERM to the probe if it runs; when it was sent (0.0: no probe to stop)."""
        probe = self._probe
        if probe is None or probe.poll() is not None:
            return 0.0
        try:
            probe.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            return 0.0
        return time.monotonic()

    def _reap_probe(self, stopped_at: float) -> None:
        """Reap the probe; one still running ``PROBE_END_S`` after its SIGTERM gets SIGKILL (in events)."""
        probe, self._probe = self._probe, None
        if probe is None:
            return
        try:
            probe.wait(timeout=max(0.0, stopped_at + PROBE_END_S - time.monotonic()) if stopped_at else 0.0)
        except subprocess.TimeoutExpired:
            self.events.append(f'SIGKILL to the graph probe: still running {time.monotonic() - stopped_at:.1f} s '
                               f'after its SIGTERM')
            probe.kill()
            probe.wait()
        probe.stdout.close()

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
            self.start_probe()                  # first: it takes a process start and rclpy's import
            for spec in self.specs:
                self._start(spec)
            if on_start:
                on_start(self)
            if not self.wait_for_graph(on_poll) and self._signal is None:
                return 0                      # the main node is done (before the graph poll saw everyone)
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
