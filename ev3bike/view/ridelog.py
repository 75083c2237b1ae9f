"""Read a ride log (format ``ev3bike-log/1``, ``docs/architecture.md``) for the replay.

A log is a CSV of integers (plus the ``phase`` word) with ``#`` comment lines:
metadata at the top, calibration results when calibration ends, and a final
``# end: reason=...``. The replay needs only a few columns; the rest are kept
as they are. Nothing here changes the file.
"""
import csv
import os
import re
from dataclasses import dataclass, field

import numpy as np

from ev3bike.errors import UserError

#: Columns the replay cannot do without.
REQUIRED = ("t_us", "phase", "theta_urad", "delta_urad")
#: Columns it uses when present (missing ones read as zero, with a note).
OPTIONAL = ("delta_dot_uradps", "speed_mmps", "drive_deg", "kick_deg", "kick_up",
            "steer_pct", "drive_pct", "kick_pct", "steer_cut", "steer_deg")

_KEY_VALUE = re.compile(r"([A-Za-z_][\w.-]*)=(\"[^\"]*\"|\S+)")


@dataclass
class Ride:
    """One run: columns as numpy arrays (integers, raw units), phases, metadata.

    ``meta`` maps each ``# key: value`` header line to its value text;
    ``end`` holds the ``key=value`` pairs of the ``# end:`` line (``reason`` at
    least, when the run ended cleanly); ``missing`` names the optional columns
    the file lacks.
    """

    columns: dict
    phase: np.ndarray
    meta: dict = field(default_factory=dict)
    end: dict = field(default_factory=dict)
    comments: list = field(default_factory=list)
    missing: tuple = ()
    source: str = ""

    @property
    def t_s(self):
        return self.columns["t_us"] * 1e-6

    @property
    def stop_reason(self):
        """The ``# end: reason=...`` of the run, or ``"none (log ends without # end:)"``."""
        return self.end.get("reason", "none (log ends without # end:)")

    def __len__(self):
        return len(self.phase)


def _parse_comment(text, meta, end):
    body = text[1:].strip()
    if not body:
        return
    key, sep, value = body.partition(":")
    key = key.strip()
    if sep and key and " " not in key:
        value = value.strip()
        if key == "end":
            for k, v in _KEY_VALUE.findall(value):
                end[k] = v.strip('"')
            if not end and value:
                end["reason"] = value
        else:
            meta[key] = value
        # key=value pairs on any comment line (calibration results) are kept too
        for k, v in _KEY_VALUE.findall(value):
            meta.setdefault(key + "." + k, v.strip('"'))


def read_ride(path):
    """Read the log at ``path`` into a :class:`Ride`.

    Raises :class:`UserError` naming the file and the problem (missing file, no
    header row, a missing required column, a value that is not an integer).
    """
    if not os.path.isfile(path):
        raise UserError("%s: no such log file" % path)
    meta, end, comments = {}, {}, []
    header, rows = None, []
    with open(path, newline="") as handle:
        for lineno, line in enumerate(handle, 1):
            if line.startswith("#"):
                comments.append(line.rstrip("\n"))
                _parse_comment(line.rstrip("\n"), meta, end)
                continue
            if not line.strip():
                continue
            cells = next(csv.reader([line]))
            if header is None:
                header = [c.strip() for c in cells]
                continue
            if len(cells) != len(header):
                if lineno and not line.endswith("\n"):
                    break       # a run cut off mid-row (power lost): keep what came before
                raise UserError("%s:%d: %d values for %d columns" % (path, lineno, len(cells), len(header)))
            rows.append(cells)
    if header is None:
        raise UserError("%s: not a ride log (no CSV header row)" % path)
    lacking = [c for c in REQUIRED if c not in header]
    if lacking:
        raise UserError("%s: not a ride log: column(s) %s missing" % (path, ", ".join(lacking)))
    if not rows:
        raise UserError("%s: the log has no rows" % path)
    index = {name: i for i, name in enumerate(header)}
    phase = np.array([r[index["phase"]].strip() for r in rows])
    columns = {}
    for name, i in index.items():
        if name == "phase":
            continue
        try:
            columns[name] = np.array([int(r[i]) for r in rows], dtype=np.int64)
        except ValueError:
            try:
                columns[name] = np.array([float(r[i]) for r in rows])
            except ValueError:
                raise UserError("%s: column %s holds a value that is not a number" % (path, name))
    missing = tuple(c for c in OPTIONAL if c not in columns)
    for name in missing:
        columns[name] = np.zeros(len(rows), dtype=np.int64)
    return Ride(columns=columns, phase=phase, meta=meta, end=end, comments=comments,
                missing=missing, source=str(path))
