"""Broken and odd ride logs: one line naming the line or column, in every reader.

Before the fix each case here was a traceback (IsADirectoryError, UnicodeDecodeError,
_csv.Error, numpy's "shapes not aligned" on a ride that fell) or silently wrong: nan/inf
read as numbers, a duplicated column replacing the first, ``# ev3bike-log/2`` read as 1,
a UTF-8 BOM spoiling the first line.
"""
import gzip
import io
import os
from contextlib import redirect_stderr, redirect_stdout

import pytest

from ev3bike.cli import main
from ev3bike.errors import ConfigError, UserError
from ev3bike.logs import read_log
from ev3bike.testing import rides as ridegen


@pytest.fixture(scope="module")
def ride(tmp_path_factory):
    return ridegen.world_ride(str(tmp_path_factory.mktemp("hostile") / "ride.csv"), seed=4, duration_s=12.0)


def lines_of(path):
    return open(path, "rb").read().split(b"\n")


def header_index(lines):
    return next(i for i, line in enumerate(lines) if line and not line.startswith(b"#"))


def change_cell(lines, row, column, value):
    h = header_index(lines)
    names = lines[h].split(b",")
    cells = lines[h + row].split(b",")
    cells[names.index(column)] = value
    out = list(lines)
    out[h + row] = b",".join(cells)
    return b"\n".join(out)


def readers(path, other):
    """Every command that reads a log, with ``path`` in the log's place."""
    return [["lab", "compare", path], ["lab", "diagnose", path, "--effect", "gain"],
            ["lab", "report", path, "--model", "lego", "--out", os.path.join(os.path.dirname(path), "r.html"),
             "--no-diagnose"],
            ["view", path, "--out", os.path.join(os.path.dirname(path), "v.html")],
            ["view", other, "--overlay", path, "--out", os.path.join(os.path.dirname(path), "o.html")]]


def error_line(argv):
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        status = main(argv)
    lines = [line for line in err.getvalue().splitlines() if line.startswith("ev3bike: error")]
    assert status == 2 and len(lines) == 1, err.getvalue()
    assert "Traceback" not in err.getvalue()
    return lines[0]


def make_cases(ride):
    lines = lines_of(ride)
    raw = b"\n".join(lines)
    h = header_index(lines)
    cr = list(lines)
    cr[h + 40] = cr[h + 40].replace(b",", b",\r", 1)
    dup = list(lines)
    dup[h] = dup[h].replace(b"steer_deg", b"gyro_dps")
    latin = list(lines)
    latin[h + 40] += b"\xe9"
    return [
        ("binary", os.urandom(2000) + b"\0", "binary"),
        ("gzip", gzip.compress(raw), "gzip"),
        ("latin-1 byte", b"\n".join(latin), "line %d: not UTF-8" % (h + 41)),
        ("stray CR", b"\n".join(cr), "line %d: not a CSV row" % (h + 41)),
        ("duplicated column", b"\n".join(dup), "gyro_dps: column appears twice"),
        ("nan cell", change_cell(lines, 40, b"gyro_dps", b"nan"), "gyro_dps: not a number"),
        ("inf cell", change_cell(lines, 40, b"steer_deg", b"-inf"), "steer_deg: not a number"),
        ("version 2", b"# ev3bike-log/2\n" + raw, "format: ev3bike-log/2"),
    ]


CASE_NAMES = ["binary", "gzip", "latin-1 byte", "stray CR", "duplicated column", "nan cell", "inf cell",
              "version 2"]


@pytest.mark.parametrize("name", CASE_NAMES)
def test_every_reader_gives_one_line(ride, tmp_path, name):
    content, words = [(c, w) for n, c, w in make_cases(ride) if n == name][0]
    path = str(tmp_path / "bad.csv")
    with open(path, "wb") as f:
        f.write(content)
    with pytest.raises(UserError, match=words.split(": ", 1)[-1]):
        read_log(path)
    for argv in readers(path, ride):
        line = error_line(argv)
        assert words in line, (argv, line)


def test_a_directory_and_an_unreadable_file(ride, tmp_path):
    d = tmp_path / "logs.csv"
    d.mkdir()
    for argv in readers(str(d), ride):
        line = error_line(argv)      # a folder is read as "its newest ride log" where a command allows it
        assert "logs.csv" in line and ("is a directory" in line or "no ride log" in line), line
    # /proc/self/mem: a file whose read fails even for root (EIO at offset 0)
    with pytest.raises(UserError, match="cannot read the log"):
        read_log("/proc/self/mem")


def test_a_utf8_bom_and_the_format_line_are_read(ride, tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf# ev3bike-log/1\n# version: ev3bike test\n" + open(ride, "rb").read())
    log = read_log(str(path))
    assert log.meta["version"] == "ev3bike test" and len(log) == len(read_log(ride))


def test_compare_and_report_on_a_ride_that_fell(tmp_path):
    from ev3bike.onboard.main import main as ride_main
    logs = tmp_path / "logs"
    assert ride_main(["--once", "--backend", "fake", "--effect", "delay:delay_s=0.1", "--log-dir", str(logs)],
                     out=io.StringIO(), err=io.StringIO(), stdin=io.StringIO("")) == 1
    (fell,) = [str(p) for p in logs.iterdir()]
    for argv in (["lab", "compare", fell], ["lab", "report", fell, "--model", "lego", "--out", str(tmp_path / "r.html")],
                 ["lab", "diagnose", fell]):
        assert "too little free riding" in error_line(argv)


@pytest.mark.parametrize("content,words", [(os.urandom(2000) + b"\0", "binary"), (b"\x1f\x8b" + os.urandom(100), "gzip"),
                                           (b"# steer_gear: x\nstep,duty_pct,t_us,pos_deg\n0,40,0,0\n", "steer_gear")])
def test_motor_id_reads_through_the_same_reader(tmp_path, content, words):
    path = tmp_path / "motorstep.csv"
    path.write_bytes(content)
    assert words in error_line(["lab", "motor-id", str(path)])
    d = tmp_path / "motorstep-1.csv"       # a folder named like a log: its newest log, of which it has none
    d.mkdir()
    assert "motorstep-1.csv: no motorstep log" in error_line(["lab", "motor-id", str(d)])
