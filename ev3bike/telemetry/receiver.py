"""The PC's end of the brick's telemetry stream: datagrams in, a telemetry copy of the log out.

Pure logic (no sockets): :meth:`Receiver.datagram` takes one datagram of the
``ev3bike-tm/1`` format (``ev3bike.onboard.telemetry`` says what the brick
sends) and keeps, per ride:

* the **copy**: a log file in the usual format (``ev3bike-log/1``, read by
  ``ev3bike lab`` and ``ev3bike view``) holding exactly the lines the brick
  sent, in order. Its header gains a ``# telemetry_copy:`` line; wherever
  datagrams were lost a ``# gap:`` line says which (``seq=A-B``) and which
  ticks are missing (``after_tick=P before_tick=Q``): gaps are marked, never
  filled. The end gets a ``# telemetry:`` line with the counts. Named after the
  brick's log, ``ride-<stamp>.telemetry.csv`` (``-2``, ... when taken; created
  with ``O_EXCL``, never overwritten), so a later ``ev3bike fetch`` of the
  brick's own log lands beside it;
* the **live state** the watch page draws: the rows as integers, the phase, the
  stop reason, the counts of datagrams and gaps.

Datagrams of a ride whose header (``H``) has not come are not written (the
copy must begin with its header); the watcher asks for the header again, and
the copy then starts with a ``# gap:`` line ``joined=1`` for what came before.
A datagram older than one already written (reordered) is dropped and counted.
"""
import os
import threading

from ev3bike import __version__
from ev3bike.onboard.log import COLUMNS, INDEX, comment_line
from ev3bike.onboard.telemetry import FORMAT

#: The live state keeps at most this many rows of a ride (10 minutes at 100 Hz).
KEEP_ROWS = 60000
_TICK = INDEX["tick"]
_PHASE = INDEX["phase"]


def open_copy(log_dir, brick_name):
    """Create ``log_dir/<brick name>.telemetry[-N].csv`` exclusively; return ``(path, fd)``."""
    if not os.path.isdir(log_dir):
        os.makedirs(log_dir)
    stem = os.path.basename(brick_name)
    if stem.endswith(".csv"):
        stem = stem[:-4]
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem) or "ride"
    n = 1
    while True:
        name = "%s.telemetry%s.csv" % (stem, "" if n == 1 else "-%d" % n)
        path = os.path.join(log_dir, name)
        try:
            return path, os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            n += 1


def _parse_row(line):
    fields = line.split(",")
    if len(fields) != len(COLUMNS):
        return None
    try:
        return [fields[i] if i == _PHASE else int(fields[i]) for i in range(len(fields))]
    except ValueError:
        return None


class RideCopy(object):
    """One ride's telemetry copy and live state."""

    def __init__(self, name, source, log_dir, first_seq, header_text):
        self.name = name
        self.source = source
        self.path, self._fd = open_copy(log_dir, name)
        self.expected = first_seq
        self.received = 0
        self.lost = 0
        self.gaps = 0
        self.late = 0
        self.last_tick = None
        self.rows = []
        self.first_row = 0          # index of rows[0] in the ride (rows beyond KEEP_ROWS are let go)
        self.gap_ticks = []         # (after_tick, before_tick) of each gap
        self.phase = None
        self.end = None             # the brick's "# end:" text
        self.calibration = None
        self.closed = False
        #: the header's ``# key: value`` lines (``backend``: ev3 or fake, ...)
        self.meta = {}
        lines = header_text.splitlines(True)
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        column_line = next((i for i, l in enumerate(lines) if not l.startswith("#")), len(lines))
        for line in lines[:column_line]:
            key, sep, value = line[1:].strip().partition(": ")
            if sep:
                self.meta.setdefault(key, value)
        note = comment_line("telemetry_copy", "brick log %s streamed from %s:%d, received by ev3bike watch "
                            "(ev3bike %s); lost datagrams are '# gap:' lines, never filled"
                            % (name, source[0], source[1], __version__))
        # the note goes among the header lines, so readers see it as metadata
        lines.insert(min(1, column_line), note)
        self._write("".join(lines))
        for line in lines[column_line + 1:]:
            self._note_comment(line)
        # joined mid-ride: the gap line waits for the first rows, which say where it ends
        self.joined_before = first_seq

    def _write(self, text):
        data = text.encode("utf-8")
        while data:
            data = data[os.write(self._fd, data):]

    def _gap(self, seq_a, seq_b, before_tick, joined=False):
        self.gaps += 1
        if not joined:
            self.lost += seq_b - seq_a + 1
        after = -1 if self.last_tick is None else self.last_tick
        self.gap_ticks.append((after, before_tick))
        self._write(comment_line("gap", "seq=%d-%d packets=%d after_tick=%d before_tick=%s%s" % (
            seq_a, seq_b, seq_b - seq_a + 1, after, "unknown" if before_tick is None else before_tick,
            " joined=1 (the watch began after these were sent)" if joined else "")))

    def _note_comment(self, line):
        body = line[1:].strip()
        if body.startswith("end:"):
            self.end = body[4:].strip()
        elif body.startswith("calibration:"):
            self.calibration = body[12:].strip()

    def data(self, seq, kind, payload):
        """A data datagram (``R`` or ``C``) with ``seq``; returns False when it was dropped as late."""
        if self.closed:
            return False
        if seq < self.expected:
            self.late += 1
            return False
        lines = payload.splitlines(True)
        first_tick = None
        parsed = []
        if kind == "R":
            for line in lines:
                row = _parse_row(line.rstrip("\n"))
                if row is not None:
                    parsed.append(row)
            if parsed:
                first_tick = parsed[0][_TICK]
        if self.joined_before:
            self._gap(0, self.joined_before - 1, first_tick, joined=True)
            self.joined_before = 0
        if seq > self.expected:
            self._gap(self.expected, seq - 1, first_tick)
        self.expected = seq + 1
        self.received += 1
        if kind == "R":
            self._write("".join(lines))
            self.rows.extend(parsed)
            if parsed:
                self.last_tick = parsed[-1][_TICK]
                self.phase = parsed[-1][_PHASE]
            if len(self.rows) > KEEP_ROWS:
                cut = len(self.rows) - KEEP_ROWS
                del self.rows[:cut]
                self.first_row += cut
        else:
            self._write("".join(lines))
            for line in lines:
                self._note_comment(line)
            if self.end is not None:
                self.close()
        return True

    def close(self, why=None):
        """Write the ``# telemetry:`` counts and close; ``why`` says why when the brick's end line never came."""
        if self.closed:
            return
        self.closed = True
        text = "received=%d lost=%d gaps=%d late=%d rows=%d" % (
            self.received, self.lost, self.gaps, self.late, self.first_row + len(self.rows))
        if why:
            text += " incomplete=%s" % why
        try:
            self._write(comment_line("telemetry", text))
        finally:
            os.close(self._fd)


class Receiver(object):
    """Datagrams of ``ev3bike-tm/1`` in; :class:`RideCopy` files in ``log_dir`` out.

    Thread-safe for one writer (the UDP loop) and readers (the page): take
    :attr:`lock` to read :attr:`current`.
    """

    def __init__(self, log_dir):
        self.log_dir = log_dir
        self.current = None
        self.finished = []          # copies of rides that ended
        self.ignored = 0            # datagrams that were not telemetry
        self.waiting = 0            # data datagrams that came before their ride's header
        self.waiting_for = None     # the ride name those were for
        self.lock = threading.Lock()

    def datagram(self, data, source):
        """Take one datagram from ``source`` (``(ip, port)``); returns its kind or None when ignored."""
        head, sep, payload = data.partition(b"\n")
        words = head.split()
        if len(words) != 4 or words[0].decode("ascii", "replace") != FORMAT or not sep:
            self.ignored += 1
            return None
        try:
            name = words[1].decode("ascii")
            seq = int(words[2])
            kind = words[3].decode("ascii")
            text = payload.decode("ascii")
        except (UnicodeDecodeError, ValueError):
            self.ignored += 1
            return None
        with self.lock:
            current = self.current
            if kind == "H":
                if current is not None and current.name == name and not current.closed:
                    return kind         # a header again (asked for, or a second watcher): nothing new
                self._finish("a new ride began before the end line came")
                self.current = RideCopy(name, source, self.log_dir, seq, text)
                self.waiting_for = None
                return kind
            if kind not in ("R", "C"):
                self.ignored += 1
                return None
            if current is None or current.name != name:
                self.waiting += 1
                self.waiting_for = name
                return None
            current.data(seq, kind, text)
            if current.closed:
                self._finish()
            return kind

    def needs_header(self):
        """True when data came for a ride whose header is not here (the watcher asks again)."""
        return self.waiting_for is not None

    def _finish(self, why=None):
        current = self.current
        if current is not None:
            current.close(why)
            self.finished.append(current)
            self.current = None

    def close(self, why="the watch stopped before the end line came"):
        with self.lock:
            self._finish(why)
