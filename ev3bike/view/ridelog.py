"""Read a ride log (format ``ev3bike-log/1``, ``docs/architecture.md``) for the replay.

A log is a CSV of integers (plus the ``phase`` word) with ``#`` comment lines:
metadata at the top, calibration results when calibration ends, and a final
``# end: reason=...``. The replay needs only a few columns; the rest are kept
as they are. Nothing here changes the file.
"""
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

#: The phases the runtime writes (docs/architecture.md); others are read too, more slowly.
PHASE_WORDS = ("calibrate", "run", "stop")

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


def _fast_table(data, header):
    """All columns parsed in one numpy call, or None when the rows are not plain.

    The phase words become numbers first; a row with a missing or non-integer
    value makes the count come out wrong, and the careful reader takes over.
    """
    if not data:
        return None
    col = header.index("phase")
    if col in (0, len(header) - 1):
        return None
    body = "\n".join(data)
    for code, word in enumerate(PHASE_WORDS):
        body = body.replace("," + word + ",", ",%d," % code)
    try:
        values = np.fromstring(body.replace("\n", ","), dtype=np.int64, sep=",")
    except ValueError:      # numpy >= 2 refuses what it cannot read to the end
        return None
    if values.size != len(data) * len(header):
        return None
    grid = values.reshape(len(data), len(header))
    if grid[:, col].min() < 0 or grid[:, col].max() >= len(PHASE_WORDS):
        return None
    table = {name: grid[:, i].copy() for i, name in enumerate(header) if i != col}
    table["phase"] = np.array(PHASE_WORDS)[grid[:, col]]
    return table


def _checked_table(data, header, path, lines):
    """Row by row, with the reason when a row is wrong; a cut-off last row is dropped."""
    rows = []
    for k, line in enumerate(data):
        cells = line.split(",")
        if len(cells) != len(header):
            if k == len(data) - 1 and lines[-1].strip():    # no newline after it: cut off
                break       # the run was cut off mid-row (power lost): keep what came before
            lineno = lines.index(line) + 1 if line in lines else 0
            raise UserError("%s:%d: %d values for %d columns" % (path, lineno, len(cells), len(header)))
        rows.append(cells)
    table = {}
    cols = list(zip(*rows)) if rows else [()] * len(header)
    for i, name in enumerate(header):
        text = np.array(cols[i], dtype=str)
        if name == "phase":
            table[name] = np.char.strip(text)
            continue
        try:
            table[name] = np.array([int(v) for v in text], dtype=np.int64)
        except ValueError:
            try:
                table[name] = np.array([float(v) for v in text])
            except ValueError:
                raise UserError("%s: column %s holds a value that is not a number" % (path, name))
    return table


def read_ride(path):
    """Read the log at ``path`` into a :class:`Ride`.

    Raises :class:`UserError` naming the file and the problem (missing file, no
    header row, a missing required column, a value that is not an integer).
    """
    if not os.path.isfile(path):
        raise UserError("%s: no such log file" % path)
    meta, end, comments = {}, {}, []
    header, data = None, []
    with open(path, newline="") as handle:
        lines = handle.read().split("\n")
    for line in lines:
        line = line.rstrip("\r")
        if line.startswith("#"):
            comments.append(line)
            _parse_comment(line, meta, end)
        elif not line.strip():
            continue
        elif header is None:
            header = [c.strip() for c in line.split(",")]
        else:
            data.append(line)
    if header is None:
        raise UserError("%s: not a ride log (no CSV header row)" % path)
    lacking = [c for c in REQUIRED if c not in header]
    if lacking:
        raise UserError("%s: not a ride log: column(s) %s missing" % (path, ", ".join(lacking)))
    table = _fast_table(data, header)
    if table is None:
        table = _checked_table(data, header, path, lines)
    if not len(table["phase"]):
        raise UserError("%s: the log has no rows" % path)
    phase = table.pop("phase")
    columns = table
    missing = tuple(c for c in OPTIONAL if c not in columns)
    for name in missing:
        columns[name] = np.zeros(len(phase), dtype=np.int64)
    return Ride(columns=columns, phase=phase, meta=meta, end=end, comments=comments,
                missing=missing, source=str(path))


def ride_from_columns(columns, comments=(), source=""):
    """A :class:`Ride` from columns already read (e.g. ``ev3bike.lab.logs.RideLog``).

    ``columns`` maps names to arrays and holds ``phase``; ``comments`` are the
    log's ``#`` lines, parsed here as :func:`read_ride` does.
    """
    meta, end = {}, {}
    for line in comments:
        _parse_comment(line.rstrip("\n"), meta, end)
    lacking = [c for c in REQUIRED if c not in columns]
    if lacking:
        raise UserError("%s: column(s) %s missing" % (source or "ride", ", ".join(lacking)))
    table = {k: np.asarray(v) for k, v in columns.items() if k != "phase"}
    phase = np.asarray(columns["phase"]).astype(str)
    missing = tuple(c for c in OPTIONAL if c not in table)
    for name in missing:
        table[name] = np.zeros(len(phase), dtype=np.int64)
    return Ride(columns=table, phase=phase, meta=meta, end=end, comments=list(comments),
                missing=missing, source=str(source))

