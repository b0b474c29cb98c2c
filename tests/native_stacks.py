"""Every thread's native stack of a process, by gdb (pure: no pytest, no ROS), for the tests' reports
of a process that hangs: ``conftest.where_stuck`` (a command past its time) and ``watchdog.py`` (a test
past its time: the pytest process and what it started)."""
from __future__ import annotations

import re
import shutil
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
