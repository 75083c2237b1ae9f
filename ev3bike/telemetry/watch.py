"""``ev3bike watch``: the brick's ride live in a browser page, and a telemetry copy of its log.

One process, two sockets and a thread:

* a UDP socket on ``--listen-port`` (48111) receives the brick's datagrams
  (:mod:`ev3bike.onboard.telemetry`) and, once a second, sends the brick a
  request (``ev3bike-watch/1``, to ``--brick``, port 48110) that switches its
  stream on for 5 s, so the stream stops by itself when the watch is gone. A
  brick started with ``--telemetry HOST:48111`` streams without being asked;
* :class:`ev3bike.telemetry.receiver.Receiver` writes the copy (``logs/``);
* an HTTP server on ``127.0.0.1`` serves the page (``watch.html``: one file,
  no network) and ``/data?ride=NAME&since=N``, the rows after the N-th as JSON,
  which the page polls five times a second.

Why a page: four signals at 100 Hz over the last ten seconds want pixels (a
terminal has 80 columns); the lab's users already open the replay and the
report in a browser; and a headless Chromium tests it as it is seen.
"""
import http.server
import json
import os
import select
import socket
import threading
import time
import urllib.parse

from ev3bike.errors import UserError
from ev3bike.onboard.log import COLUMNS
from ev3bike.onboard.telemetry import REQUEST, REQUEST_PORT, WATCH_PORT, parse_address, resolve

from .receiver import Receiver

PAGE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "watch.html")
#: Seconds between requests to the brick (its lease is 5 s).
REQUEST_EVERY_S = 1.0
#: A ride whose datagrams stop this long is closed as incomplete.
IDLE_S = 5.0
#: At most this many rows in one /data answer (the page asks again at once for more).
MAX_ROWS_PER_ANSWER = 5000


class _Handler(http.server.BaseHTTPRequestHandler):
    watch = None        # set on the subclass made per server

    def log_message(self, *args):
        pass            # no line per request on the terminal

    def do_GET(self):
        url = urllib.parse.urlsplit(self.path)
        if url.path in ("/", "/index.html"):
            with open(PAGE, "rb") as f:
                self._send(200, "text/html; charset=utf-8", f.read())
        elif url.path == "/data":
            query = urllib.parse.parse_qs(url.query)
            try:
                since = int(query.get("since", ["0"])[0])
            except ValueError:
                since = 0
            body = json.dumps(self.watch.snapshot(query.get("ride", [""])[0], since))
            self._send(200, "application/json", body.encode("utf-8"))
        else:
            self._send(404, "text/plain", b"not here\n")

    def _send(self, code, kind, body):
        try:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):
            pass        # the page went away mid-answer


class Watch(object):
    """The receiving socket, the copy writer and the page's server (see the module docstring)."""

    def __init__(self, log_dir, brick=None, listen_port=WATCH_PORT, http_port=8765, listen_host=""):
        self.receiver = Receiver(log_dir)
        self.brick = brick
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((listen_host, listen_port))
        except OSError as exc:
            self.sock.close()
            raise UserError("--listen-port %d: cannot listen there (%s); is another ev3bike watch "
                            "running?" % (listen_port, exc.strerror or exc))
        self.sock.setblocking(False)
        self.listen_port = self.sock.getsockname()[1]
        handler = type("Handler", (_Handler,), {"watch": self})
        try:
            self.http = http.server.ThreadingHTTPServer(("127.0.0.1", http_port), handler)
        except OSError as exc:
            self.sock.close()
            raise UserError("--http-port %d: cannot serve the page there (%s)" % (http_port, exc.strerror or exc))
        self.http.daemon_threads = True
        self.started = time.monotonic()
        self.last_datagram = None
        self.datagrams = 0
        self.requests_sent = 0
        self.request_errors = 0
        self.stopping = False
        self.strangers = 0

    @property
    def url(self):
        return "http://127.0.0.1:%d/" % self.http.server_address[1]

    # -- the page's data -------------------------------------------------------
    def snapshot(self, ride, since):
        """What ``/data`` answers: the rows of the current (or last) ride after ``since``, and the status."""
        r = self.receiver
        with r.lock:
            copy = r.current or (r.finished[-1] if r.finished else None)
            status = {"brick": "%s:%d" % self.brick if self.brick else None,
                      "listen_port": self.listen_port, "datagrams": self.datagrams,
                      "seen_s_ago": None if self.last_datagram is None else
                      round(time.monotonic() - self.last_datagram, 1),
                      "rides": len(r.finished) + (1 if r.current else 0)}
            if copy is None:
                return {"ride": None, "columns": list(COLUMNS), "rows": [], "next": 0, "status": status}
            if ride != copy.name:
                since = 0
            start = max(since, copy.first_row) - copy.first_row
            rows = copy.rows[start:start + MAX_ROWS_PER_ANSWER]
            status.update(live=not copy.closed, phase=copy.phase, end=copy.end, copy=copy.path,
                          received=copy.received, lost=copy.lost, gaps=copy.gaps, late=copy.late,
                          calibration=copy.calibration, source="%s:%d" % copy.source,
                          backend=copy.meta.get("backend"))
            return {"ride": copy.name, "columns": list(COLUMNS), "rows": rows,
                    "next": copy.first_row + start + len(rows), "gaps": copy.gap_ticks, "status": status}

    # -- the loop ----------------------------------------------------------------
    def request(self):
        """Ask the brick to stream to us (and for the header when we lack one)."""
        if self.brick is None:
            return
        want_header = self.receiver.current is None or self.receiver.needs_header()
        try:
            self.sock.sendto(REQUEST + (b" header" if want_header else b""), self.brick)
            self.requests_sent += 1
        except OSError:
            self.request_errors += 1        # no route to the brick yet: try again in a second

    def run(self, seconds=None, rides=None, say=None):
        """Receive until ``seconds`` have passed or ``rides`` rides ended (None: until Ctrl-C)."""
        thread = threading.Thread(target=self.http.serve_forever, kwargs={"poll_interval": 0.2})
        thread.daemon = True
        thread.start()
        say = say or (lambda line: None)
        next_request = 0.0
        shown = set()
        try:
            while True:
                now = time.monotonic()
                if self.stopping or seconds is not None and now - self.started >= seconds:
                    return
                if now >= next_request:
                    self.request()
                    next_request = now + REQUEST_EVERY_S
                ready, _, _ = select.select([self.sock], [], [], 0.2)
                if ready:
                    self._drain()
                r = self.receiver
                cur = r.current
                if cur is not None and cur.name not in shown:
                    shown.add(cur.name)
                    say("ride %s from %s:%d -> %s" % (cur.name, cur.source[0], cur.source[1], cur.path))
                if cur is not None and self.last_datagram is not None and \
                        time.monotonic() - self.last_datagram > IDLE_S:
                    r.close("no datagram for %.0f s" % IDLE_S)
                for done in r.finished:
                    if id(done) not in shown:
                        shown.add(id(done))
                        say("ride %s ended: %s; %d datagrams, %d lost in %d gaps -> %s" % (
                            done.name, done.end or "no end line", done.received, done.lost, done.gaps, done.path))
                if rides is not None and len(r.finished) >= rides:
                    return
        finally:
            self.close()

    def stop(self):
        """Ask :meth:`run` (in another thread) to end within a fifth of a second."""
        self.stopping = True

    def _drain(self):
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return      # an ICMP error for a request (the brick not there yet)
            if self.brick is not None and addr[0] != self.brick[0]:
                self.strangers += 1     # told the brick: nobody else writes files here
                continue
            self.datagrams += 1
            self.last_datagram = time.monotonic()
            self.receiver.datagram(data, addr)

    def close(self):
        self.receiver.close()
        if self.brick is not None:
            try:
                self.sock.sendto(REQUEST + b" stop", self.brick)
            except OSError:
                pass
        self.http.shutdown()
        self.http.server_close()
        self.sock.close()


def brick_address(text):
    """``--brick`` -> ``(ip, port)`` or None (``none``: only listen)."""
    if text is None or text.strip().lower() == "none":
        return None
    host, port = parse_address(text, REQUEST_PORT, what="--brick")
    return resolve(host, port, what="--brick")
