"""A ride as the replay sees it: the PC reader's :class:`~ev3bike.logs.RideLog` plus what only the replay needs.

The project has one log reader, :func:`ev3bike.logs.read_log` (it checks the
columns, drops a row cut off by a crash, warns about time going backwards). The
replay wraps its result: it also needs the estimator's ``theta_urad`` and
``delta_urad`` (refused, naming the column, when absent), reads the columns it
only decorates with (``drive_deg``, ``kick_deg``, ...) as zero when an older log
lacks them, and splits the ``key=value`` pairs of the ``# end:`` and
``# calibration:`` lines. Nothing here changes the file or the lab's object.
"""

import numpy as np

from ev3bike.errors import ConfigError, UserError
from ev3bike.logs import RideLog, read_log
from ev3bike.onboard.log import parse_pairs

#: Columns the replay needs beyond the lab's ``REQUIRED`` (the estimator's angles).
NEEDED = ("theta_urad", "delta_urad")
#: Columns the replay draws when present (missing ones read as zero; ``missing`` names them).
OPTIONAL = ("delta_dot_uradps", "drive_deg", "kick_deg", "drive_pct", "kick_pct", "steer_cut")


def key_values(text):
    """``{"reason": "obstacle", ...}`` from ``reason=obstacle fault=0 ...``: the log writer's own
    reader (:func:`ev3bike.onboard.log.parse_pairs`: quoted values, with spaces, come back whole)."""
    return parse_pairs(text)


class Replay(object):
    """One run for the replay: ``log`` (the lab's RideLog), ``columns``, ``phase``, ``meta``, ``end``.

    ``columns`` are the lab's arrays (not copied) plus zero arrays for the
    ``missing`` optional columns; ``meta`` the lab's header map plus
    ``"calibration.kick_zero_deg"``-style keys for the pairs of each line;
    ``end`` the pairs of ``# end:`` (``reason`` at least, when the run ended cleanly).
    """

    def __init__(self, log):
        lacking = [c for c in NEEDED if c not in log.columns]
        if lacking:
            raise ConfigError(lacking[0], "column missing from the log (the replay draws the "
                                          "estimator's theta_urad and delta_urad)", source=log.source)
        self.log = log
        self.source = str(log.source)
        self.phase = np.asarray(log.columns["phase"]).astype(str)
        self.missing = tuple(c for c in OPTIONAL if c not in log.columns)
        self.columns = dict(log.columns)
        for name in self.missing:
            self.columns[name] = np.zeros(len(log))
        self.meta = dict(log.meta)
        for key, value in log.meta.items():
            for k, v in key_values(value).items():
                self.meta.setdefault(key + "." + k, v)
        self.end = key_values(log.meta.get("end", ""))
        if not self.end and log.meta.get("end"):
            self.end = {"reason": log.meta["end"]}
        self.comments = log.comments

    @property
    def t_s(self):
        return self.log.t_s

    @property
    def stop_reason(self):
        """The ``# end: reason=...`` of the run, or ``"none (log ends without # end:)"``."""
        return self.end.get("reason", "none (log ends without # end:)")

    def __len__(self):
        return len(self.log)


def read_ride(path):
    """Read the log at ``path`` with the lab's reader into a :class:`Replay`."""
    return Replay(read_log(str(path)))


def as_ride(source):
    """A :class:`Replay` from a log path, a Replay or the lab's RideLog."""
    if isinstance(source, Replay):
        return source
    if isinstance(source, RideLog):
        return Replay(source)
    if isinstance(source, str) or hasattr(source, "__fspath__"):
        return read_ride(source)
    raise UserError("the replay needs a log path, a Replay or a lab RideLog, not %s" % type(source).__name__)
