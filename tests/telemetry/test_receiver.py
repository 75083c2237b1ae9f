"""The PC's receiver (ev3bike/telemetry/receiver.py): the datagrams the real brick sender makes, in;
a telemetry copy that matches the brick's log row for row, gaps marked and never filled, out."""
import os
import re
import socket

from ev3bike.logs import read_log
from ev3bike.onboard.log import COLUMNS, comment_line
from ev3bike.onboard.telemetry import ROWS_PER_PACKET, Sender
from ev3bike.telemetry.receiver import Receiver


def _row(k, phase):
    return tuple([k, 10000 * k, phase] + [(k * 13 + 5 * i) % 401 - 200 for i in range(len(COLUMNS) - 3)])


def brick_ride(tmp_path, n=400, calibrate=120):
    """A brick's log written by the real StreamingLog; returns (its path, the datagrams in order)."""
    pc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pc.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    pc.bind(("127.0.0.1", 0))
    sender = Sender.open(fixed="127.0.0.1:%d" % pc.getsockname()[1])
    log = sender.open_log(str(tmp_path / "brick"), [("backend", "fake"), ("gains", "g.yaml")])
    for k in range(n):
        phase = "calibrate" if k < calibrate else ("run" if k < n - 50 else "stop")
        # the lab wants free ticks: kick_up (column 19) = 1 in the run phase
        row = list(_row(k, phase))
        row[COLUMNS.index("kick_up")] = 1 if phase == "run" else 0
        row[COLUMNS.index("steer_cut")] = 0
        log.row(tuple(row))
        if k == calibrate - 1:
            log.comment("calibration", "gyro_offset_dps=0.25 kick_zero_deg=-2 samples=100")
    log.close("end", "reason=obstacle fault=0 ticks=%d" % n)
    pc.settimeout(1.0)
    got = []
    while len(got) < sender.sent:
        got.append(pc.recvfrom(65536))
    pc.close()
    sender.close()
    return log.path, got


def _body(path):
    """The rows of a log file, as lines, and its comment lines."""
    with open(path) as f:
        lines = f.read().splitlines()
    rows = [l for l in lines if l and not l.startswith("#")][1:]
    return rows, [l for l in lines if l.startswith("#")]


def _seq(datagram):
    return int(datagram[0].split(b"\n", 1)[0].split()[2])


def _kind(datagram):
    return datagram[0].split(b"\n", 1)[0].split()[3].decode()


def test_every_datagram_received_the_copy_is_the_brick_log_row_for_row(tmp_path):
    path, datagrams = brick_ride(tmp_path)
    receiver = Receiver(str(tmp_path / "pc"))
    for data, addr in datagrams:
        receiver.datagram(data, addr)
    assert receiver.current is None and len(receiver.finished) == 1      # the end line closed it
    copy = receiver.finished[0]
    assert os.path.basename(copy.path) == os.path.basename(path)[:-4] + ".telemetry.csv"
    brick_rows, brick_comments = _body(path)
    copy_rows, copy_comments = _body(copy.path)
    assert copy_rows == brick_rows
    # the brick's comment lines, in the same places, plus the copy's own two
    assert [c for c in copy_comments if not c.startswith(("# telemetry_copy:", "# telemetry:"))] == brick_comments
    assert copy_comments[1].startswith("# telemetry_copy: brick log %s" % os.path.basename(path))
    assert copy_comments[-1] == "# telemetry: received=%d lost=0 gaps=0 late=0 rows=400" % (len(datagrams) - 1)
    # the lab reads it as any log, and the view's stop reason is the brick's
    log = read_log(copy.path)
    assert log.n == 400 and log.meta["telemetry_copy"].startswith("brick log")
    assert "reason=obstacle" in log.meta["end"]


def test_lost_datagrams_are_gaps_marked_with_their_ticks_never_filled(tmp_path):
    path, datagrams = brick_ride(tmp_path)
    # full datagrams of rows: the second of the calibration, then the second and third of the run
    # phase (one gap of two datagrams) and its sixth: three gaps, two of them inside the run phase
    full = [(_seq(d), d[0].split(b"\n")[1].split(b",")[2]) for d in datagrams
            if _kind(d) == "R" and len(d[0].split(b"\n")) == ROWS_PER_PACKET + 2]
    calibrate = [q for q, phase in full if phase == b"calibrate"]
    run = [q for q, phase in full if phase == b"run"]
    lose = {calibrate[1], run[1], run[2], run[5]}
    assert run[2] == run[1] + 1
    receiver = Receiver(str(tmp_path / "pc"))
    for d in datagrams:
        if _kind(d) == "H" or _seq(d) not in lose:
            receiver.datagram(*d)
    copy = receiver.finished[0]
    brick_rows, _ = _body(path)
    copy_rows, comments = _body(copy.path)
    by_tick = dict((int(r.split(",")[0]), r) for r in brick_rows)
    # every row that came is the brick's row of that tick, unchanged
    assert all(by_tick[int(r.split(",")[0])] == r for r in copy_rows)
    ticks = [int(r.split(",")[0]) for r in copy_rows]
    gaps = [c for c in comments if c.startswith("# gap:")]
    assert len(gaps) == 3
    # each gap line sits where the rows jump and names the ticks on either side
    with open(copy.path) as f:
        lines = [l for l in f.read().splitlines() if l and (not l.startswith("#") or l.startswith("# gap:"))][1:]
    missing_ticks = 0
    for i, line in enumerate(lines):
        if line.startswith("# gap:"):
            fields = dict(re.findall(r"(\w+)=(\S+)", line))
            before, after = lines[i - 1], lines[i + 1]
            assert int(fields["after_tick"]) == int(before.split(",")[0])
            assert int(fields["before_tick"]) == int(after.split(",")[0])
            missing_ticks += int(fields["before_tick"]) - int(fields["after_tick"]) - 1
    assert missing_ticks == 400 - len(copy_rows) == 4 * ROWS_PER_PACKET     # four full batches of rows, nothing else
    assert sorted(set(range(400)) - set(ticks)) == sorted(
        t for d in datagrams if _kind(d) == "R" and _seq(d) in lose
        for t in (int(l.split(b",")[0]) for l in d[0].split(b"\n")[1:] if l))
    assert comments[-1].startswith("# telemetry: received=%d lost=4 gaps=3" % (len(datagrams) - 1 - 4))
    # the replay reads it too, with the brick's stop reason
    from ev3bike.view import read_ride
    assert read_ride(copy.path).stop_reason == "obstacle"
    # the lab reads it; its segments never run across a gap
    log = read_log(copy.path)
    segments = log.segments(min_len=2)
    assert len(segments) == 3           # the run phase's rows, cut in three by the two gaps inside it
    for a, b in segments:
        assert (log["tick"][a + 1:b] - log["tick"][a:b - 1] == 1).all()


def test_a_watch_that_joins_mid_ride_or_misses_the_header(tmp_path):
    path, datagrams = brick_ride(tmp_path)
    header = datagrams[0]
    receiver = Receiver(str(tmp_path / "pc"))
    # the header lost: the data is not written (a copy must begin with its header), and the watch asks again
    for d in datagrams[1:6]:
        assert receiver.datagram(*d) is None
    assert receiver.needs_header() and receiver.current is None
    # the header the brick sends again when asked: its seq is the next datagram's
    data, addr = header
    text = data.decode()
    first = text.split("\n", 1)
    again = ("%s\n%s" % (first[0].rsplit(" ", 2)[0] + " 6 H", first[1])).encode()
    receiver.datagram(again, addr)
    assert not receiver.needs_header()
    for d in datagrams[6:]:
        receiver.datagram(*d)
    copy = receiver.finished[0]
    rows, comments = _body(copy.path)
    gaps = [c for c in comments if c.startswith("# gap:")]
    assert gaps == [comment_line("gap", "seq=0-5 packets=6 after_tick=-1 before_tick=%s joined=1 (the watch "
                                        "began after these were sent)" % rows[0].split(",")[0]).rstrip("\n")]
    brick_rows, _ = _body(path)
    assert rows == brick_rows[-len(rows):]
    assert "lost=0" in comments[-1]                 # joining late is not a loss


def test_a_late_datagram_is_dropped_and_a_ride_without_its_end_is_closed_as_incomplete(tmp_path):
    path, datagrams = brick_ride(tmp_path)
    receiver = Receiver(str(tmp_path / "pc"))
    order = datagrams[:5] + [datagrams[6], datagrams[5]] + datagrams[7:-1]      # 5 after 6; the end lost
    for d in order:
        receiver.datagram(*d)
    assert receiver.current is not None
    receiver.close("the watch stopped")
    copy = receiver.finished[0]
    _, comments = _body(copy.path)
    assert " late=1 " in comments[-1] and comments[-1].endswith(" incomplete=the watch stopped")
    assert not any(c.startswith("# end:") for c in comments)
    assert receiver.datagram(b"not telemetry\n", ("127.0.0.1", 1)) is None and receiver.ignored == 1


def test_copies_never_overwrite(tmp_path):
    path, datagrams = brick_ride(tmp_path)
    names = []
    for _ in range(3):
        receiver = Receiver(str(tmp_path / "pc"))
        for d in datagrams:
            receiver.datagram(*d)
        names.append(os.path.basename(receiver.finished[0].path))
    stem = os.path.basename(path)[:-4]
    assert names == [stem + ".telemetry.csv", stem + ".telemetry-2.csv", stem + ".telemetry-3.csv"]
    bodies = [_body(str(tmp_path / "pc" / n))[0] for n in names]
    assert bodies[0] == bodies[1] == bodies[2] == _body(path)[0]
