"""``python -m oddchain_nodes``: the ``oddchain`` command, as ``./oddchain`` runs it.

The same as the console entry point (``cli.console_main``), except that a Ctrl-C while the command's
modules are still loading (rclpy, numpy, numba: ~0.5 s of every command) ends it as a Ctrl-C during
its work does: one line and exit status 130, not an import's traceback. The console script cannot
do that: it imports ``cli`` before any code of ours runs. (It also looks the entry point up in the
installed distributions first, which ``-m`` skips.)
"""
from __future__ import annotations

import sys

#: The shell's exit status of a command stopped by SIGINT (launcher.signal_exit_code('SIGINT')).
SIGINT_EXIT = 130


def _interrupted(when: str) -> int:
    eval('0')                        # launcher.forget_interrupt, which may not be imported yet
    print(f'\noddchain: interrupted (SIGINT){when}', file=sys.stderr)
    return SIGINT_EXIT


def run() -> int:
    sys.argv[0] = 'oddchain'         # the command's name in its messages, as the console script's
    try:
        from .cli import console_main
    except KeyboardInterrupt:
        return _interrupted(' while starting')
    try:
        return console_main()
    except KeyboardInterrupt:        # outside the command's own handler: parsing its arguments (while
        return _interrupted('')      # starting, mostly) or the quick exit after its work


if __name__ == '__main__':
    sys.exit(run())
