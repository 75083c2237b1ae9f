"""Naming logs on the command line: a file, a folder (its newest log), or ``latest``.

``latest`` is the newest log of its kind in ``logs/`` under the current directory (where
``python3 -m ev3bike`` writes them); a folder stands for the newest log in it. "Newest" is
the last written (modification time; the name, which carries the start time, breaks a tie).
A shell pattern a user typed, ``logs/ride-*.csv``, reaches the command as the files it matched.
"""
import glob
import os

from ev3bike.errors import UserError

LATEST = "latest"
DEFAULT_DIR = "logs"
#: the file names of each kind of log
PATTERNS = {"ride": "ride-*.csv", "motorstep": "motorstep-*.csv"}
HOW = {"ride": "python3 -m ev3bike --once", "motorstep": "python3 -m ev3bike motor-step --duty 40,50,60,70"}


def newest(folder, kind="ride"):
    """The newest log of ``kind`` in ``folder``; a UserError naming the folder when it has none."""
    found = glob.glob(os.path.join(folder, PATTERNS[kind]))
    if not found:
        raise UserError("%s: no %s log (%s) in it; record one first (%s)"
                        % (folder, kind, PATTERNS[kind], HOW[kind]))
    return max(found, key=lambda p: (os.path.getmtime(p), p))


def resolve_log(arg, kind="ride"):
    """The log file ``arg`` names: itself, the newest in a folder, or for ``latest`` the newest in ``logs/``."""
    if arg == LATEST and not os.path.exists(arg):
        return newest(DEFAULT_DIR, kind)
    if os.path.isdir(arg):
        return newest(arg, kind)
    return arg


def resolve_logs(args, kind="ride"):
    """:func:`resolve_log` of each argument, in order, each once."""
    out = []
    for a in args:
        p = resolve_log(a, kind)
        if p not in out:
            out.append(p)
    return out


def one_log(args, command, kind="ride"):
    """The single log a command that reads one was given (a pattern that matched several is refused)."""
    logs = resolve_logs(args, kind)
    if len(logs) != 1:
        raise UserError("%s reads one log, got %d (%s%s); name one, or 'latest' for the newest"
                        % (command, len(logs), ", ".join(logs[:3]), ", ..." if len(logs) > 3 else ""))
    return logs[0]
