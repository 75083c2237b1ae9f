"""The brick's telemetry sender (ev3bike/onboard/telemetry.py) over real loopback UDP sockets.

What is checked: the file is the plain log's, byte for byte, whatever the network does; the
datagrams carry the file's own lines, ROWS_PER_PACKET rows each, numbered; requests switch the stream on,
renew it and stop it; a receiver that is full, slow or gone costs the file nothing.
"""
import os
import socket

import pytest

from ev3bike.errors import UserError
from ev3bike.onboard import telemetry
from ev3bike.onboard.log import COLUMNS, LogWriter
from ev3bike.onboard.telemetry import ROWS_PER_PACKET, Sender, parse_address


def _row(k, phase="run"):
    values = [k, 10000 * k, phase] + [(k * 7 + i) % 301 - 150 for i in range(len(COLUMNS) - 3)]
    return tuple(values)


def _pc_socket(rcvbuf=None):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if rcvbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def _drain(sock, limit=10000):
    got = []
    sock.settimeout(0.2)
    for _ in range(limit):
        try:
            got.append(sock.recv(65536))
        except socket.timeout:
            break
    return got


def _ride(log, n, calibrate=30):
    for k in range(n):
        log.row(_row(k, "calibrate" if k < calibrate else "run"))
        if k == calibrate - 1:
            log.comment("calibration", "gyro_offset_dps=0.5 kick_zero_deg=-3 samples=10")
    log.close("end", "reason=time_limit fault=0 ticks=%d" % n)


def _plain(tmp_path, n):
    log = LogWriter.create(str(tmp_path / "plain"), [("backend", "fake")], when=0)
    _ride(log, n)
    with open(log.path) as f:
        return f.read()


def _batches(n):
    """The datagrams' row counts for ``n`` rows written between two comment lines."""
    return [ROWS_PER_PACKET] * (n // ROWS_PER_PACKET) + ([n % ROWS_PER_PACKET] if n % ROWS_PER_PACKET else [])


def _split(datagram):
    head, _, payload = datagram.decode("ascii").partition("\n")
    fmt, name, seq, kind = head.split()
    assert fmt == telemetry.FORMAT
    return name, int(seq), kind, payload


def test_the_file_is_the_plain_logs_and_the_datagrams_carry_its_lines(tmp_path):
    pc = _pc_socket()
    sender = Sender.open(fixed="127.0.0.1:%d" % pc.getsockname()[1])
    log = sender.open_log(str(tmp_path / "logs"), [("backend", "fake")])
    n = 100
    _ride(log, n)
    with open(log.path) as f:
        text = f.read()
    assert text == _plain(tmp_path, n)              # the network changed nothing in the file
    got = [_split(d) for d in _drain(pc)]
    name = os.path.basename(log.path)
    assert all(g[0] == name for g in got)
    kinds = [g[2] for g in got]
    assert kinds[0] == "H" and got[0][3] == log.header_text and got[0][1] == 0
    data = got[1:]
    assert [g[1] for g in data] == list(range(len(data)))   # numbered 0, 1, 2 ... without holes
    rows = [g for g in data if g[2] == "R"]
    # 30 calibrate rows: full batches, then the rest before the comment; then the 70 rows likewise
    assert [len(g[3].splitlines()) for g in rows] == _batches(30) + _batches(70)
    assert max(len(d) for d in _drain(pc) or [b""]) == 0
    # the lines, in order, are the file's lines after its header
    streamed = "".join(g[3] for g in data)
    assert streamed == text[len(log.header_text):]
    assert sender.sent == len(got) and sender.dropped == 0
    sender.close()
    pc.close()


def test_off_unless_asked_a_request_switches_it_on_renews_and_stops(tmp_path):
    now = [100.0]
    sender = Sender.open(listen_port=None, clock=lambda: now[0])
    # bound to an ephemeral port by hand: the test must not take the brick's port
    sender.sock.bind(("127.0.0.1", 0))
    sender.listening = True
    brick = ("127.0.0.1", sender.port)
    log = sender.open_log(str(tmp_path / "logs"), [("backend", "fake")])
    pc = _pc_socket()
    k = 0

    def rows(n):
        nonlocal k
        for _ in range(n):
            log.row(_row(k))
            k += 1

    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    assert sender.sent == 0                               # nobody asked: nothing sent
    pc.sendto(telemetry.REQUEST + b" header", brick)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)  # one poll in these
    got = [_split(d) for d in _drain(pc)]
    # the poll is the last batch's: the header at once, rows from the next batch on
    # its seq counts the 16 batches made while nobody listened: the watch sees what it missed
    n = 2 * telemetry.POLL_EVERY_PACKETS
    assert [g[2] for g in got] == ["H"] and got[0][3] == log.header_text and got[0][1] == n
    rows(2 * ROWS_PER_PACKET)
    got = [_split(d) for d in _drain(pc)]
    assert [(g[1], g[2]) for g in got] == [(n, "R"), (n + 1, "R")]
    assert [int(line.split(",")[0]) for g in got for line in g[3].splitlines()] == list(range(k - 2 * ROWS_PER_PACKET, k))
    # not renewed: the lease runs out at the next poll after LEASE_S
    now[0] += telemetry.LEASE_S + 1
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    _drain(pc)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    assert _drain(pc) == []
    # asked again, then told to stop
    pc.sendto(telemetry.REQUEST, brick)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    assert _drain(pc)
    pc.sendto(telemetry.REQUEST + b" stop", brick)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    _drain(pc)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    assert _drain(pc) == []
    # something that is not a request changes nothing
    pc.sendto(b"hello", brick)
    rows(ROWS_PER_PACKET * telemetry.POLL_EVERY_PACKETS)
    assert _drain(pc) == [] and sender.dest is None
    log.close()
    sender.close()
    pc.close()


@pytest.mark.parametrize("receiver", ["full", "gone", "nobody"])
def test_a_full_gone_or_absent_receiver_costs_the_file_nothing(tmp_path, receiver):
    pc = _pc_socket(rcvbuf=4096)
    port = pc.getsockname()[1]
    if receiver == "gone":
        pc.close()
    elif receiver == "nobody":
        port = 9        # discard: nothing listens on loopback there
    sender = Sender.open(fixed="127.0.0.1:%d" % port)
    log = sender.open_log(str(tmp_path / "logs"), [("backend", "fake")])
    n = 3000
    _ride(log, n)
    with open(log.path) as f:
        assert f.read() == _plain(tmp_path, n)
    expected = 1 + 2 + (30 // ROWS_PER_PACKET + 1) + -(-(n - 30) // ROWS_PER_PACKET)
    assert sender.sent + sender.dropped == expected
    if receiver == "full":
        got = _drain(pc)
        assert 0 < len(got) < expected          # the small buffer took some, the rest were dropped
        pc.close()
    sender.close()


def test_the_addresses_are_checked_before_the_ride():
    assert parse_address("192.168.0.10:48111") == ("192.168.0.10", 48111)
    assert parse_address("bike.local", 5) == ("bike.local", 5)
    for bad, word in (("192.168.0.10", "HOST:PORT"), (":48111", "HOST:PORT"), ("h:0", "1-65535"),
                      ("h:x", "1-65535"), ("h:70000", "1-65535")):
        with pytest.raises(UserError, match=word):
            parse_address(bad)
    with pytest.raises(UserError, match="cannot resolve"):
        Sender.open(fixed="no-such-host.invalid:48111")


def test_the_destination_is_a_numeric_address_resolved_once_before_the_ride(tmp_path):
    """A name given to --telemetry is looked up by Sender.open, before the ride; every sendto gets
    the numeric address as bytes, which CPython's socket takes as it is (no lookup, no idna codec
    on a tick); a request's source address is kept so too."""
    pc = _pc_socket()
    port = pc.getsockname()[1]
    sender = Sender.open(fixed="localhost:%d" % port)
    assert sender.dest == (b"127.0.0.1", port) and sender.where() == "127.0.0.1:%d" % port
    log = sender.open_log(str(tmp_path / "logs"), [("backend", "fake")])
    for k in range(ROWS_PER_PACKET):
        log.row(_row(k))
    got = [_split(d) for d in _drain(pc)]
    assert [g[2] for g in got] == ["H", "R"]        # sent to that address
    log.close()
    sender.close()
    # a request's source (a str host from recvfrom) becomes the same bytes form
    listening = Sender.open()
    listening.sock.bind(("127.0.0.1", 0))
    listening.request(telemetry.REQUEST, ("127.0.0.1", port), 0.0)
    assert listening.dest == (b"127.0.0.1", port) and listening.peer == ("127.0.0.1", port)
    listening.close()
    pc.close()


def test_flushes_at_any_row_leave_the_datagrams_whole(tmp_path):
    """The ride also flushes on its clock (once a second, any row count): the rows a flush
    wrote before a datagram was full go in the next one, in order, none twice."""
    pc = _pc_socket()
    sender = Sender.open(fixed="127.0.0.1:%d" % pc.getsockname()[1])
    log = sender.open_log(str(tmp_path / "logs"), [("backend", "fake")], flush_every=50)
    for k in range(500):
        log.row(_row(k))
        if k % 37 == 36:
            log.flush()
    log.close("end", "reason=time_limit")
    got = [_split(d) for d in _drain(pc)]
    rows = [g for g in got if g[2] == "R"]
    assert [len(g[3].splitlines()) for g in rows] == _batches(500)
    assert [int(l.split(",")[0]) for g in rows for l in g[3].splitlines()] == list(range(500))
    with open(log.path) as f:
        assert f.read() == log.header_text + "".join(g[3] for g in got[1:])
    sender.close()
    pc.close()


def test_bad_telemetry_options_are_one_line_before_the_ride(tmp_path, capsys):
    """``python3 -m ev3bike``: an unusable --telemetry or --telemetry-port is refused (exit 2) before
    any log or motor; 'off' turns listening off."""
    from ev3bike.onboard.main import main
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("", 0))
    logs = tmp_path / "logs"
    try:
        cases = (
            (["--telemetry", "no-such-host.invalid:48111"], "--telemetry no-such-host.invalid:48111: cannot resolve"),
            (["--telemetry", "127.0.0.1"], "expected HOST:PORT"),
            (["--telemetry-port", str(taken.getsockname()[1])], "cannot listen there"),
            (["--telemetry-port", "http"], "expected a UDP port 1-65535 or 'off'"),
        )
        for extra, said in cases:
            status = main(["--once", "--backend", "fake", "--log-dir", str(logs)] + extra)
            err = capsys.readouterr().err
            assert status == 2 and said in err, (extra, err)
            assert "Traceback" not in err and not logs.exists()
    finally:
        taken.close()
    status = main(["--once", "--backend", "fake", "--log-dir", str(logs), "--time-limit", "0.5",
                   "--telemetry-port", "off"])
    out = capsys.readouterr().out
    assert status == 0 and "telemetry:" not in out and len(os.listdir(str(logs))) == 1
