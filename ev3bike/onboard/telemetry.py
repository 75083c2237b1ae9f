"""Live telemetry: the ride's log rows over UDP to a PC (format ``ev3bike-tm/1``).

The thesis watched its signals live through Simulink's external mode; here the
brick sends the very lines its log writer makes (:class:`StreamingLog` reuses
each formatted row: nothing is formatted twice) to one PC, as UDP datagrams on
whatever link the brick has (USB, Wi-Fi, Bluetooth PAN).

**Cost on the tick.** A tick costs what the plain log's costs (the datagrams
take their rows from the log's own buffer); rows are batched
:data:`ROWS_PER_PACKET` to a datagram,
one ``sendto`` on a non-blocking socket; requests from a PC are read with one
``recvfrom`` every :data:`POLL_EVERY_PACKETS` batches (about once a second).
That is 1/36 + 1/108 = 0.037 system calls per tick at most (the budget is one
per 10 ticks), plus one datagram per comment line (calibration, end) and one
header datagram per new watcher. A send that fails for any reason (buffer
full, receiver gone, link down: ``EAGAIN``, ``ENOBUFS``, ``ECONNREFUSED``,
``ENETUNREACH``, ...) drops that datagram and the tick goes on: a slow or dead
link costs a gap on the PC's screen, never a late tick on the brick. The file
on the SD card gets every row whatever happens here.

**Who gets it.** Nobody by default. ``--telemetry HOST:PORT`` streams every
ride to that address from its first tick. ``--telemetry-port PORT`` listens for
a PC's request there (on the ev3 backend it listens on :data:`REQUEST_PORT` unless
``off``); a request datagram ``ev3bike-watch/1 [header] [stop]`` makes the
stream go to the request's source address for :data:`LEASE_S` seconds (the PC
renews it every second), ``header`` asks for the ride's header again, ``stop``
ends the lease. One destination at a time: the latest requester, else the
fixed one.

**Datagrams.** One line ``ev3bike-tm/1 <log name> <seq> <kind>`` then the
payload, the log file's own text (ASCII):

* ``H`` the header lines and the column line as in the file, then the comment
  lines written so far; its ``seq`` is that of the next data datagram (it uses
  none itself). Sent when a ride starts (to a destination already known) and to
  a new watcher;
* ``R`` up to :data:`ROWS_PER_PACKET` rows;
* ``C`` one comment line (``# calibration: ...``, ``# end: ...``).

``seq`` counts the data datagrams (``R`` and ``C``) of a ride from 0, whether
sent, dropped or made while nobody listened, so a gap on the PC is a gap in
``seq`` (a watch that joins mid-ride sees one from 0). A new log name is a new ride.

Python 3.5, standard library only.
"""
import os
import time

from ev3bike.errors import UserError
from ev3bike.onboard.log import LogWriter

FORMAT = "ev3bike-tm/1"
#: The request a PC sends (its first word).
REQUEST = b"ev3bike-watch/1"
#: Where the brick listens for requests, and where ``ev3bike watch`` listens for the stream.
REQUEST_PORT = 48110
WATCH_PORT = 48111
#: Rows per datagram: 36 rows (~3.4 kB) every 0.36 s. Most of a datagram's cost on the tick comes
#: with each datagram (the send path, cold once in so many ticks), so fewer, larger datagrams cost
#: the tick less than 12 rows (~1.1 kB, one Ethernet/Wi-Fi frame) or 24 did: docs/telemetry.md
#: "Figures". On a 1500-byte link it goes as three IP fragments; a lost fragment loses its
#: datagram: a gap of 36 rows, marked as any other.
ROWS_PER_PACKET = 36
#: A request is read every this many batches (108 ticks, about a second).
POLL_EVERY_PACKETS = 3
#: A request's stream lasts this long (seconds of the brick's monotonic clock) unless renewed.
LEASE_S = 5.0
#: Largest request read; a longer datagram is cut (and then not a request).
REQUEST_MAX = 256


def parse_address(text, default_port=None, what="--telemetry"):
    """``HOST:PORT`` (or ``HOST`` with ``default_port``) -> ``(host, port)``; UserError naming ``what``."""
    host, sep, port = str(text).strip().rpartition(":")
    if not sep:
        host, port = port, None
    if not host:
        raise UserError("%s %s: expected HOST:PORT, e.g. 192.168.0.10:%d" % (what, text, WATCH_PORT))
    if port is None:
        if default_port is None:
            raise UserError("%s %s: expected HOST:PORT, e.g. %s:%d" % (what, text, host, WATCH_PORT))
        return host, default_port
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 < number < 65536:
        raise UserError("%s %s: the port must be a number 1-65535, got %r" % (what, text, port))
    return host, number


def resolve(host, port, what="--telemetry"):
    """An IPv4 ``(ip, port)`` for ``host`` (looked up once, before the ride: never on a tick)."""
    import _socket      # here, not at the top: a ride without telemetry never loads it (see Sender.open)
    try:
        infos = _socket.getaddrinfo(host, port, _socket.AF_INET, _socket.SOCK_DGRAM)
    except (_socket.gaierror, UnicodeError) as exc:
        raise UserError("%s %s:%d: cannot resolve %s (%s)" % (what, host, port, host,
                                                               getattr(exc, "strerror", None) or exc))
    return infos[0][4][:2]


def wire_address(addr):
    """``(ip, port)`` -> ``(b"ip", port)``, the form every ``sendto`` gets.

    A ``str`` host goes through CPython's host-name converter on every ``sendto``: the ``idna``
    codec (hundreds of Python calls) for a host that is not plain ASCII, and for every host in
    CPythons older than the ASCII shortcut (3.6.15 and 3.11.7 have it: no Python call inside a
    ``sendto`` to a numeric str host; the brick's 3.5.3 was not checked, no 3.5 here). ``bytes``
    is taken as it is by every CPython 3. The address is numeric already (:func:`resolve`, or a
    request's source), so no ``sendto`` looks a name up.
    """
    return (addr[0].encode("ascii"), addr[1])


class Sender(object):
    """The brick's end of the stream, one per program (it lives across resident rides).

    >>> sender = Sender.open(fixed="192.168.0.10:48111", listen_port=None)
    >>> log = sender.open_log("logs", header)      # a StreamingLog: rows go to the file and here
    """

    def __init__(self, sock, fixed=None, listening=False, clock=time.monotonic):
        self.sock = sock
        self.fixed = fixed
        self.listening = listening
        self.clock = clock
        #: where datagrams go now (None: nowhere; else numeric ``(b"ip", port)``, :func:`wire_address`),
        #: the requester (as ``recvfrom`` gave it) and its lease's end
        self.dest = fixed
        self.peer = None
        self.lease_end = 0.0
        self.name = ""
        self.prefix = ""
        self.seq = 0
        self.batches = 0
        self.header = ""
        self.comments = []
        #: counters for the summary and the tests
        self.sent = 0
        self.dropped = 0
        self.requests = 0

    @classmethod
    def open(cls, fixed=None, listen_port=None, clock=time.monotonic):
        """A sender streaming to ``fixed`` (``"HOST:PORT"``) and/or hearing requests on ``listen_port``.

        UserError (one line) for a bad address or a port that cannot be bound.
        """
        # _socket is imported only by a program that streams or listens: the start-up of one that does
        # neither stays as it was before telemetry (benchmarks/startup.py). _socket, not socket: the C
        # socket type has every method used here (setblocking, bind, sendto, recvfrom, getsockname,
        # close) with the same errors; socket.py's wrapper adds makefile, sendfile and enum-typed
        # attributes, none of them used, and loads selectors and array (3 modules more at the start-up
        # of the brick, which listens by default)
        import _socket
        dest = wire_address(resolve(*parse_address(fixed))) if fixed else None
        sock = _socket.socket(_socket.AF_INET, _socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            if listen_port:
                try:
                    sock.bind(("", listen_port))
                except OSError as exc:
                    raise UserError("--telemetry-port %d: cannot listen there (%s); another "
                                    "ev3bike running? Use another port or 'off'"
                                    % (listen_port, exc.strerror or exc))
        except Exception:
            sock.close()
            raise
        return cls(sock, dest, bool(listen_port), clock)

    @property
    def port(self):
        """The local UDP port (requests go here when listening)."""
        return self.sock.getsockname()[1]

    def where(self):
        """``"ip:port"`` the datagrams go to now, or None."""
        return None if self.dest is None else "%s:%d" % (self.dest[0].decode("ascii"), self.dest[1])

    def open_log(self, log_dir, header, flush_every=100):
        """A new :class:`StreamingLog` in ``log_dir`` whose lines also come here."""
        log = StreamingLog.create(log_dir, header, flush_every)
        log.sender = self
        self.start_ride(os.path.basename(log.path), log.header_text)
        return log

    def start_ride(self, name, header_text):
        self.name = name
        self.prefix = "%s %s " % (FORMAT, name)
        self.seq = 0
        self.header = header_text
        self.comments = []
        if self.peer is not None and self.clock() > self.lease_end:
            self.peer = None        # the watcher went away between rides
            self.dest = self.fixed
        if self.dest is not None:
            self.send_header()

    # -- sending: every datagram one sendto, never waiting -------------------
    def _send(self, text):
        try:
            self.sock.sendto(text.encode("ascii", "replace"), self.dest)
            self.sent += 1
        except OSError:         # full, refused, unreachable, down: drop it, the ride goes on
            self.dropped += 1

    def send_header(self):
        self._send("%s%d H\n%s%s" % (self.prefix, self.seq, self.header, "".join(self.comments)))

    def rows(self, batch):
        """Send ``batch`` (a list of formatted rows) if anyone listens; poll requests now and then."""
        if self.dest is not None:
            # _send inline: one Python call fewer per datagram
            try:
                self.sock.sendto(("%s%d R\n%s" % (self.prefix, self.seq, "".join(batch))).encode("ascii", "replace"),
                                 self.dest)
                self.sent += 1
            except OSError:
                self.dropped += 1
        self.seq += 1
        self.batches += 1
        if self.listening and self.batches % POLL_EVERY_PACKETS == 0:
            self.poll()

    def comment(self, line):
        self.comments.append(line)
        if self.dest is not None:
            self._send("%s%d C\n%s" % (self.prefix, self.seq, line))
        self.seq += 1

    # -- requests --------------------------------------------------------------
    def poll(self):
        """Read at most one request (one recvfrom); expire a lease that was not renewed."""
        now = self.clock()
        try:
            data, addr = self.sock.recvfrom(REQUEST_MAX)
        except OSError:         # nothing waiting (EAGAIN), or an ICMP error queued by a send
            data = None
        if data is not None:
            self.request(data, addr, now)
        if self.peer is not None and now > self.lease_end:
            self.peer = None
            self.dest = self.fixed

    def request(self, data, addr, now):
        words = data.split()
        if not words or words[0] != REQUEST:
            return
        self.requests += 1
        if b"stop" in words[1:]:
            if addr == self.peer:
                self.peer = None
                self.dest = self.fixed
            return
        dest = wire_address(addr)     # once per request (about a second), never per datagram
        new = dest != self.dest
        self.peer = addr
        self.dest = dest
        self.lease_end = now + LEASE_S
        if (new or b"header" in words[1:]) and self.name:
            self.send_header()

    def close(self):
        self.sock.close()


class StreamingLog(LogWriter):
    """A :class:`LogWriter` whose rows and comment lines also go to a :class:`Sender`.

    The row is formatted once (``ROW_FORMAT % values``) into the file's buffer
    (:attr:`rows`), and the datagrams take their rows from there: a tick costs
    what a plain log's tick costs (one append, one ``len``, one compare against
    :attr:`mark`), and the work of a datagram (:meth:`due`) comes every
    :data:`ROWS_PER_PACKET` rows. The file is
    written as by :class:`LogWriter`, whatever the network does.
    """

    sender = None

    def __init__(self, path, raw, flush_every=100):
        LogWriter.__init__(self, path, raw, flush_every)
        #: rows of :attr:`rows` already in a datagram
        self.given = 0
        #: rows written to the file by a flush but in no datagram yet (fewer than a datagram's)
        self.carry = []
        #: ``len(rows)`` at which :meth:`row` has something to do: a datagram is full, or the buffer
        self.mark = min(ROWS_PER_PACKET, flush_every)

    def due(self):
        """A datagram's rows are in :attr:`rows` (or the file's buffer is full): send, flush."""
        rows = self.rows
        start = self.given
        carry = self.carry
        end = start + ROWS_PER_PACKET - len(carry)
        if len(rows) >= end:
            self.given = end
            if carry:               # rows a flush wrote before this datagram was full go first
                self.carry = []
                carry.extend(rows[start:end])
                self.sender.rows(carry)
            else:                   # the usual case: one slice, no second list
                self.sender.rows(rows[start:end])
        if len(rows) >= self.flush_every:
            self.flush()
        else:
            self.mark = min(self.given + ROWS_PER_PACKET - len(self.carry), self.flush_every)

    def flush(self):
        rows = self.rows
        if self.given < len(rows):
            self.carry.extend(rows[self.given:])
        self.given = 0
        LogWriter.flush(self)
        self.mark = min(ROWS_PER_PACKET - len(self.carry), self.flush_every)

    def write_comment(self, line):
        # the file first (its flush keeps the rows no datagram has had in carry): what the
        # network does must never cost the SD card a line
        LogWriter.write_comment(self, line)
        batch, self.carry = self.carry, []
        self.mark = min(ROWS_PER_PACKET, self.flush_every)
        try:
            if batch:
                self.sender.rows(batch)     # the rows before the comment go first
            self.sender.comment(line)
        except Exception:
            pass
