"""``ev3bike watch``'s two sockets (ev3bike/telemetry/watch.py), loopback only: it asks the brick's
sender for the stream, receives it, writes the copy and answers the page's /data with the rows."""
import json
import os
import socket
import threading
import time
import urllib.request

from ev3bike.onboard.log import COLUMNS
from ev3bike.onboard.telemetry import POLL_EVERY_PACKETS, ROWS_PER_PACKET, Sender
from ev3bike.telemetry.watch import Watch


def _get(url):
    with urllib.request.urlopen(url, timeout=5) as answer:
        return answer.headers.get("Content-Type"), answer.read()


def test_the_watch_asks_receives_copies_and_serves(tmp_path):
    # the brick's sender, listening on an ephemeral loopback port (not the brick's 48110)
    sender = Sender.open()
    sender.sock.bind(("127.0.0.1", 0))
    sender.listening = True
    watch = Watch(str(tmp_path / "pc"), brick=("127.0.0.1", sender.port), listen_port=0, http_port=0,
                  listen_host="127.0.0.1")
    said = []
    thread = threading.Thread(target=watch.run, kwargs={"seconds": 60, "rides": 1, "say": said.append})
    thread.start()
    try:
        kind, page = _get(watch.url)
        assert kind.startswith("text/html") and b'<output id="status"' in page and b"ev3bike watch" in page
        kind, body = _get(watch.url + "data?since=0")
        first = json.loads(body)
        assert first["ride"] is None and first["columns"] == list(COLUMNS)
        log = sender.open_log(str(tmp_path / "brick"), [("backend", "fake")])
        k = 0
        deadline = time.monotonic() + 30
        # ride until the watch's request has been heard (a poll every 96 rows), then 200 rows more
        while sender.dest is None and time.monotonic() < deadline:
            for _ in range(ROWS_PER_PACKET * POLL_EVERY_PACKETS):
                log.row(tuple([k, k * 10000, "run"] + [k % 5] * (len(COLUMNS) - 3)))
                k += 1
            time.sleep(0.05)
        # the request's source, kept numeric and as bytes: no sendto parses a name (wire_address)
        assert sender.dest == (b"127.0.0.1", watch.listen_port)
        assert sender.where() == "127.0.0.1:%d" % watch.listen_port
        joined_at = k
        for _ in range(200):
            log.row(tuple([k, k * 10000, "run"] + [k % 5] * (len(COLUMNS) - 3)))
            k += 1
        log.close("end", "reason=time_limit fault=0")
        thread.join(30)
        assert not thread.is_alive()
    finally:
        if thread.is_alive():
            watch.stop()
            thread.join(10)
        sender.close()
    assert watch.strangers == 0
    copy = watch.receiver.finished[0]
    assert copy.end == "reason=time_limit fault=0" and copy.lost == 0
    with open(log.path) as f:
        brick_rows = [l for l in f.read().splitlines() if l and not l.startswith("#")][1:]
    with open(copy.path) as f:
        text = f.read()
    rows = [l for l in text.splitlines() if l and not l.startswith("#")][1:]
    assert rows == brick_rows[joined_at:]           # from the first batch after the request, all of it
    assert "joined=1" in text
    assert any("ride %s ended: reason=time_limit" % os.path.basename(log.path) in line for line in said)
    snap = watch.snapshot("", 0)                     # what the page would get (the server is closed now)
    assert snap["ride"] == os.path.basename(log.path) and len(snap["rows"]) == 200
    assert snap["rows"][0][0] == joined_at and snap["status"]["live"] is False


def test_an_empty_brick_address_only_listens_and_a_taken_port_is_one_line(tmp_path):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("", 0))
    try:
        try:
            Watch(str(tmp_path), listen_port=taken.getsockname()[1], http_port=0)
        except Exception as exc:     # UserError: one line naming the option
            assert "--listen-port %d: cannot listen there" % taken.getsockname()[1] in str(exc)
        else:
            raise AssertionError("a taken port was accepted")
    finally:
        taken.close()


def test_told_the_brick_the_watch_takes_datagrams_from_it_alone(tmp_path):
    watch = Watch(str(tmp_path / "pc"), brick=("127.0.0.2", 48110), listen_port=0, http_port=0,
                  listen_host="127.0.0.1")
    thread = threading.Thread(target=watch.run, kwargs={"seconds": 60})
    thread.start()
    try:
        other = Sender.open(fixed="127.0.0.1:%d" % watch.listen_port)     # from 127.0.0.1: not the brick
        log = other.open_log(str(tmp_path / "brick"), [("backend", "fake")])
        for k in range(50):
            log.row(tuple([k, k * 10000, "run"] + [0] * (len(COLUMNS) - 3)))
        log.close("end", "reason=time_limit fault=0")
        other.close()
        deadline = time.monotonic() + 10
        while watch.strangers < other.sent and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        watch.stop()
        thread.join(10)
    assert watch.strangers == other.sent > 0 and watch.datagrams == 0
    assert not (tmp_path / "pc").exists()
