"""The test session's watchdog: a process of its own beside pytest that ends a test still running past
its time limit, saying where everything was.

A make test in CI (2026-12-24) hung in one test until CI's 90 minutes were up, and said nothing: the
last line was 69 dots. A hang in native code (a Fast DDS or rcl call of the launcher that runs inside
pytest) holds pytest's main thread, and maybe the GIL, so no timeout of pytest's own can act; this
process can.

conftest.py starts it with pytest's real stderr and writes to its stdin, a line each:
``start LIMIT_S REPORT_FILE NODEID`` when a test's setup begins, ``end`` when its teardown is over.
EOF (pytest has ended, however it ended) ends the watchdog. When a test is still running LIMIT_S
after its start, the watchdog

1. writes every thread's native stack (gdb) of pytest and of each process it started (its
   descendants) to REPORT_FILE, and the telling frames of them to stderr;
2. SIGKILLs those descendants: a test that waits for them (a launch waiting for its bridge) then
   fails as a test, with the report (conftest adds REPORT_FILE to its failure), and the session goes on;
3. if the test has still not ended ``GRACE_S`` later (LIMIT_S, if shorter), pytest itself is stuck:
   it sets pytest's core limit to 0 and sends SIGABRT, on which pytest's faulthandler writes every
   Python thread's stack to stderr and pytest dies, so that make test fails at once with where it was.
"""
from __future__ import annotations

import os
import select
import signal
import sys
import time

from native_stacks import abort_for_python_stacks, children, command_line, gdb_stacks, telling_lines

GRACE_S = 60.0


def descendants(pid: int) -> list[int]:
    """The processes below ``pid`` in the process tree (this one aside), parents before children."""
    out, todo = [], [pid]
    while todo:
        kids = sorted(c for c in children(todo.pop(0)) if c != os.getpid())
        out += kids
        todo += kids
    return out


def report(pytest_pid: int, nodeid: str, limit: float, path: str) -> None:
    say = lambda s: print(f'[watchdog] {s}', file=sys.stderr, flush=True)   # noqa: E731
    say(f'{nodeid} still running after {limit:.0f} s: the native stacks of pytest (pid {pytest_pid}) and of '
        f'the processes it started, then SIGKILL to those (all of gdb\'s output: {path})')
    with open(path, 'w') as fh:
        for pid in [pytest_pid] + descendants(pytest_pid):
            head = f'===== pid {pid}: {command_line(pid)[:200] or "(gone)"}'
            text = gdb_stacks(pid, timeout=60)
            fh.write(f'{head}\n{text}\n')
            fh.flush()
            print(f'{head}\n{telling_lines(text, most=80)}', file=sys.stderr, flush=True)
    for pid in reversed(descendants(pytest_pid)):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def main() -> None:
    pytest_pid = os.getppid()
    test = None                  # the running test: {'due': when to act next, 'killed': its processes were}
    buf = b''
    while True:
        wait = None if test is None else max(0.0, test['due'] - time.monotonic())
        if select.select([sys.stdin.fileno()], [], [], wait)[0]:
            chunk = os.read(sys.stdin.fileno(), 4096)
            if not chunk:
                return                                  # pytest has ended
            buf += chunk
            while b'\n' in buf:
                line, buf = buf.split(b'\n', 1)
                words = line.decode().split(' ', 3)
                if words[0] == 'start':
                    limit = float(words[1])
                    test = {'due': time.monotonic() + limit, 'limit': limit, 'report': words[2],
                            'nodeid': words[3], 'killed': False}
                elif words[0] == 'end':
                    test = None
        elif test is not None and not test['killed']:
            report(pytest_pid, test['nodeid'], test['limit'], test['report'])
            test.update(due=time.monotonic() + min(GRACE_S, test['limit']), killed=True)
        elif test is not None:
            grace = min(GRACE_S, test['limit'])
            print(f'[watchdog] {test["nodeid"]} has not ended {grace:.0f} s after its processes were killed: '
                  'pytest itself is stuck; SIGABRT to it (its Python stacks follow)', file=sys.stderr, flush=True)
            abort_for_python_stacks(pytest_pid)
            return


if __name__ == '__main__':
    main()
