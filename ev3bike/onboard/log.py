"""The ride log: one CSV file per run, integers only (format ``ev3bike-log/1``).

``logs/ride-YYYYmmdd-HHMMSS.csv`` (then ``-2``, ``-3``, ... : a file is never
overwritten; it is created with ``O_EXCL``). Comment lines start with ``#``:
the header (format, version, backend and its ``describe()``, gains file and
sha256, start date), a ``# calibration:`` line when calibration ends and an
``# end:`` line at the end. ``pandas.read_csv(path, comment="#")`` reads it.
The columns are :data:`COLUMN_TABLE` (docs/log.md is generated from it).

Why integers only: the brick has no FPU, so formatting a float is a long
software routine; a row of ``%d`` fields costs no float formatting at all.
Rows are kept in memory and written with one unbuffered ``write`` of whole
lines: the ride flushes once a second of its clock (:mod:`.statemachine`),
:meth:`LogWriter.row` every ``flush_every`` rows, and every comment line
flushes, so a process killed with SIGKILL leaves a file that ends on a
complete row.

Python 3.5, standard library only.
"""
import os
import re
import time

FORMAT = "ev3bike-log/1"

#: The log's columns, the one definition: ``(name, unit, meaning)`` in file order. The
#: writer's row (:mod:`.statemachine`), the PC readers (``ev3bike.logs``,
#: ``ev3bike.view.ridelog``), the test rides and ``docs/log.md`` (checked by
#: ``tests/onboard/test_onboard_log.py``) all take the names from here. Every column
#: is an integer but ``phase``. A new column goes at the end: readers look columns up
#: by name, and an older log simply lacks it.
COLUMN_TABLE = (
    ("tick", "-", "tick number from 0 (ticks run; skipped deadlines show in `t_us`)"),
    ("t_us", "us", "start of the tick since the ride started (monotonic clock; simulated on the fake backend)"),
    ("phase", "-", "`calibrate`, `run` or `stop`: the phase the tick began in. The tick that decides a stop "
                   "is the last row of its phase (a signal's is the first `stop` row)"),
    ("gyro_dps", "deg/s", "raw gyro reading, offset not removed (two gyros: their mean, rounded)"),
    ("steer_deg", "deg", "steer motor encoder, raw (fork angle = `steer_deg / gear`)"),
    ("drive_deg", "deg", "drive encoder, last read (every `slow_read_every` ticks)"),
    ("kick_deg", "deg", "kickstand encoder, last read (read only while it moves)"),
    ("dist_mm", "mm", "ultrasonic, last read (2550: nothing in range)"),
    ("battery_mv", "mV", "battery voltage, last read"),
    ("speed_mmps", "mm/s", "forward speed from drive-encoder differences (deg -> m via `wheel_radius_m`)"),
    ("steer_pct", "%", "steer duty written this tick (0 while cut, on the kickstand, or stopped)"),
    ("drive_pct", "%", "drive duty in force (written only when it changes)"),
    ("kick_pct", "%", "kickstand duty in force (negative: pressing down)"),
    ("u_ppm", "1e-6", "controller output `u` before rounding, excitation included, clipped to [-1, 1] "
                      "(0 when not balancing)"),
    ("exc_ppm", "1e-6", "the excitation part of `u`"),
    ("theta_urad", "1e-6 rad", "the lean estimate `x[k|k-1]` the tick's `u` was computed from "
                               "(0 during calibration)"),
    ("delta_urad", "1e-6 rad", "the steer estimate, as `theta_urad`"),
    ("theta_dot_uradps", "1e-6 rad/s", "the estimated lean rate"),
    ("delta_dot_uradps", "1e-6 rad/s", "the estimated steer rate"),
    ("kick_up", "0/1", "1 when the kickstand is off the ground (raising, up or lowering) at the end of the tick"),
    ("steer_cut", "0/1", "1 when the steer motor was cut (`|delta| > steer_cutoff_deg`)"),
    ("duration_us", "us", "the tick's work: from its start to the moment its row is made (reads, maths, "
                          "writes; not the row's formatting nor the flush)"),
    ("late_us", "us", "how late the tick started against its deadline"),
    ("overruns", "-", "cumulative count of ticks whose work ended after the next deadline"),
    ("steer_latency_us", "us", "when this tick's steer duty was written, from the tick's start (its first act "
                               "is the gyro read): the moment `set_steer_pct` returned; -1 when no steer duty "
                               "was written (calibration, the motor stopped: cut, idle on the kickstand, after "
                               "an emergency)"),
)

#: The names alone, in file order.
COLUMNS = tuple(c[0] for c in COLUMN_TABLE)
#: name -> position in a row.
INDEX = dict((name, i) for i, name in enumerate(COLUMNS))
#: One row: ``ROW_FORMAT % values`` with ``values`` in :data:`COLUMNS` order (one C call, no float).
ROW_FORMAT = ",".join("%s" if name == "phase" else "%d" for name in COLUMNS) + "\n"


def row_values(values):
    """A row's tuple from a mapping name -> value (for writers off the hot path: test rides, tools).

    A missing or unknown name raises ``KeyError`` naming it.
    """
    unknown = [name for name in values if name not in INDEX]
    if unknown:
        raise KeyError("not a log column: %s" % ", ".join(sorted(unknown)))
    return tuple(values[name] for name in COLUMNS)


def markdown_table():
    """The column table of ``docs/log.md``, generated from :data:`COLUMN_TABLE`."""
    lines = ["| column | unit | what |", "| --- | --- | --- |"]
    for name, unit, meaning in COLUMN_TABLE:
        lines.append("| `%s` | %s | %s |" % (name, unit, meaning))
    return "\n".join(lines) + "\n"


def _clean(text):
    """One line of header text: no newline may end the comment early."""
    return str(text).replace("\r", " ").replace("\n", " ")


#: What makes a header value need quotes: a space of any kind, a quote, a backslash or ``=``.
#: One regular-expression search, not a Python call per character (the header is written at
#: every ride's start, on the brick too).
_NEEDS_QUOTES = re.compile(r'[\s"\\=]')


def _quoted(value):
    text = str(value)
    if text and _NEEDS_QUOTES.search(text) is None:
        return text
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def pairs(items):
    """``key=value`` pairs for a header line; a value with a space, quote, ``=`` or nothing is
    quoted (``params="my bike.yaml"``, backslash escapes), so :func:`parse_pairs` reads it back whole."""
    return " ".join("%s=%s" % (key, _quoted(value)) for key, value in items)


_PAIR = re.compile(r'([A-Za-z_][\w.-]*)=("(?:[^"\\]|\\.)*"|\S*)')
_ESCAPE = re.compile(r"\\(.)")


def parse_pairs(text):
    """``{"params": "my bike.yaml", ...}`` from a header line written by :func:`pairs` (or older,
    unquoted ones)."""
    out = {}
    for key, value in _PAIR.findall(text or ""):
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = _ESCAPE.sub(r"\1", value[1:-1])
        out[key] = value
    return out


def comment_line(key, text):
    """The log's ``# key: text`` line, newline included (a newline inside cannot end it early)."""
    return "# %s: %s\n" % (_clean(key), _clean(text))


def open_new_log(log_dir, when=None):
    """Create ``log_dir/ride-<date>[-N].csv`` exclusively; return ``(path, raw file)``."""
    if not os.path.isdir(log_dir):
        os.makedirs(log_dir)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when))
    n = 1
    while True:
        name = "ride-%s.csv" % stamp if n == 1 else "ride-%s-%d.csv" % (stamp, n)
        path = os.path.join(log_dir, name)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            n += 1
            continue
        return path, os.fdopen(fd, "wb", buffering=0)


class LogWriter(object):
    """Write one ride's log.

    >>> log = LogWriter.create("logs", header_fields)
    >>> log.row((tick, t_us, "run", ...))     # values in COLUMNS order, integers except the phase
    >>> log.comment("calibration", "gyro_offset_dps=... kick_zero_deg=...")
    >>> log.close("end", "reason=obstacle ticks=1234")
    """

    def __init__(self, path, raw, flush_every=100):
        self.path = path
        self._raw = raw
        #: Formatted rows not yet written. A hot loop may do :meth:`row`'s work itself, without
        #: its Python call (the ride does, :mod:`.statemachine`): append ``ROW_FORMAT % values``
        #: here, then call :meth:`due` once ``len(rows) >= mark``. A flush empties the list in
        #: place, so a reference to it stays good.
        self.rows = []
        self.flush_every = flush_every
        #: ``len(rows)`` at which :meth:`due` has work to do (here: the flush every ``flush_every`` rows).
        self.mark = flush_every
        self.header_text = ""
        self.rows_written = 0
        self.flushes = 0
        self.closed = False

    @classmethod
    def create(cls, log_dir, header, flush_every=100, when=None):
        """A new log file in ``log_dir`` with ``header`` (a list of (key, value)) and the column line."""
        path, raw = open_new_log(log_dir, when)
        log = cls(path, raw, flush_every)
        lines = ["# %s\n" % FORMAT]
        for key, value in header:
            lines.append(comment_line(key, value))
        lines.append(",".join(COLUMNS) + "\n")
        #: The header as written: comment lines and the column line (telemetry sends it too).
        log.header_text = "".join(lines)
        log._write(log.header_text)
        return log

    def _write(self, text):
        data = text.encode("utf-8")
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            view = view[n:]
        self.flushes += 1

    def row(self, values):
        """Append one tick's row; the file gets it at the next flush."""
        rows = self.rows
        rows.append(ROW_FORMAT % values)
        if len(rows) >= self.mark:
            self.due()

    def due(self):
        """``len(rows)`` reached :attr:`mark`: flush (a subclass may have more to do there)."""
        self.flush()

    def flush(self):
        rows = self.rows
        if rows and not self.closed:
            text = "".join(rows)
            self.rows_written += len(rows)
            del rows[:]         # in place: appenders keep their reference
            self._write(text)

    def comment(self, key, text):
        """A ``# key: text`` line after the rows so far (flushes)."""
        if self.closed:
            return
        self.write_comment(comment_line(key, text))

    def write_comment(self, line):
        """Flush the rows so far, then write the comment ``line`` (from :func:`comment_line`)."""
        self.flush()
        self._write(line)

    def close(self, key="end", text=""):
        """Flush, write the ``# end:`` line and close. Safe to call twice."""
        if self.closed:
            return
        try:
            self.comment(key, text)
        finally:
            self.closed = True
            self._raw.close()
