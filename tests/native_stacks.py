"""Where a process that hangs is, for the tests' reports of it (pure: no pytest, no ROS):
``conftest.where_stuck`` (a command past its time) and ``watchdog.py`` (a test past its time: the
pytest process and what it started). Every thread's native stack (gdb), the Python stacks (SIGABRT
under PYTHONFAULTHANDLER), and the process tree and command lines from /proc."""
from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import subprocess

#: Native frames worth showing in a report (the whole of gdb's output goes to a file).
TELLING_FRAME = re.compile(r'^Thread |^#\d+ .* in (?!__futex|__GI___futex|start_thread|\?\?).*'
                           r'(eprosima|rcl|rmw|boost|sem_|mutex|flock|poll|recv|sleep|wait)')


def gdb_stacks(pid: int, timeout: float = 120) -> str:
    """gdb's ``thread apply all bt 30`` of process ``pid`` (it stops the process while it reads)."""
    if shutil.which('gdb') is None:
        return 'no gdb on this machine: no native stacks'
    try:
        return subprocess.run(['gdb', '-nx', '-batch', '-p', str(pid), '-ex', 'thread apply all bt 30'],
                              capture_output=True, text=True, timeout=timeout).stdout
    except subprocess.TimeoutExpired:
        return f'gdb did not attach within {timeout:.0f} s'


def telling_lines(text: str, most: int = 300) -> str:
    """The thread headers and the telling frames of gdb's output, each cut to 240 characters."""
    telling = [line for line in text.splitlines() if TELLING_FRAME.search(line)]
    return '\n'.join(line[:240] for line in telling[:most])


def abort_for_python_stacks(pid: int) -> None:
    """SIGABRT to ``pid``, its core limit set to 0 first (no core file where core dumps are on): a
    process with Python's fault handler on (tools/in-env, pytest's own) writes its Python stacks to
    its stderr and dies."""
    try:
        resource.prlimit(pid, resource.RLIMIT_CORE, (0, 0))
        os.kill(pid, signal.SIGABRT)
    except ProcessLookupError:
        pass


def stat_fields(pid) -> list[str]:
    """The fields of /proc/PID/stat after the command name (field 3 on), [] if there is no such process."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, NotADirectoryError):
        return []


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (e.g. the nodes a launcher started)."""
    return [int(d) for d in os.listdir('/proc') if d.isdigit() and stat_fields(d)[1:2] == [str(pid)]]


def command_line(pid) -> str:
    """The command line of ``pid``, its arguments joined by spaces; '' if there is no such process."""
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as fh:
            return fh.read().replace(b'\0', b' ').decode(errors='replace').strip()
    except (FileNotFoundError, ProcessLookupError, NotADirectoryError):
        return ''
