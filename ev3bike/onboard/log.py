"""The ride log: one CSV file per run, integers only (format ``ev3bike-log/1``).

``logs/ride-YYYYmmdd-HHMMSS.csv`` (then ``-2``, ``-3``, ... : a file is never
overwritten; it is created with ``O_EXCL``). Comment lines start with ``#``:
the header (format, version, backend and its ``describe()``, gains file and
sha256, start date), a ``# calibration:`` line when calibration ends and an
``# end:`` line at the end. ``pandas.read_csv(path, comment="#")`` reads it.
The columns are those of docs/architecture.md; docs/log.md explains each.

Why integers only: the brick has no FPU, so formatting a float is a long
software routine; a row of 24 ``%d`` fields costs no float formatting at all.
Rows are kept in memory and written with one unbuffered ``write`` of whole
lines: the ride flushes once a second of its clock (:mod:`.statemachine`),
:meth:`RideLog.row` every ``flush_every`` rows, and every comment line
flushes, so a process killed with SIGKILL leaves a file that ends on a
complete row.

Python 3.5, standard library only.
"""
import os
import time

FORMAT = "ev3bike-log/1"

COLUMNS = ("tick", "t_us", "phase", "gyro_dps", "steer_deg", "drive_deg", "kick_deg", "dist_mm",
           "battery_mv", "speed_mmps", "steer_pct", "drive_pct", "kick_pct", "u_ppm", "exc_ppm",
           "theta_urad", "delta_urad", "theta_dot_uradps", "delta_dot_uradps", "kick_up", "steer_cut",
           "duration_us", "late_us", "overruns")

ROW_FORMAT = "%d,%d,%s," + ",".join(["%d"] * (len(COLUMNS) - 3)) + "\n"


def _clean(text):
    """One line of header text: no newline may end the comment early."""
    return str(text).replace("\r", " ").replace("\n", " ")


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


class RideLog(object):
    """Write one ride's log.

    >>> log = RideLog.create("logs", header_fields)
    >>> log.row((tick, t_us, "run", ...))     # 24 values, integers except the phase
    >>> log.comment("calibration", "gyro_offset_dps=... kick_zero_deg=...")
    >>> log.close("end", "reason=obstacle ticks=1234")
    """

    def __init__(self, path, raw, flush_every=100):
        self.path = path
        self._raw = raw
        #: Formatted rows not yet written. A hot loop may append ``ROW_FORMAT % values``
        #: here itself (one C call instead of :meth:`row`) and call :meth:`flush` on its clock.
        self.rows = []
        self.flush_every = flush_every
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
            lines.append("# %s: %s\n" % (_clean(key), _clean(value)))
        lines.append(",".join(COLUMNS) + "\n")
        log._write("".join(lines))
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
        if len(rows) >= self.flush_every:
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
        self.flush()
        self._write("# %s: %s\n" % (_clean(key), _clean(text)))

    def close(self, key="end", text=""):
        """Flush, write the ``# end:`` line and close. Safe to call twice."""
        if self.closed:
            return
        try:
            self.comment(key, text)
        finally:
            self.closed = True
            self._raw.close()
