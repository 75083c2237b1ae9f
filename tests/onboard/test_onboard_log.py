"""The ride log: names, header, integer rows, flushing, readable by pandas, survives SIGKILL."""
import csv
import os
import signal
import sys
import time

import pandas as pd
import pytest

from onboard_helpers import REPO
from ev3bike.onboard.log import (COLUMN_TABLE, COLUMNS, ROW_FORMAT, LogWriter, markdown_table, pairs,
                                 parse_pairs, row_values)

ROW = (0, 0, "calibrate") + tuple(range(len(COLUMNS) - 3))


def _row(tick, phase="run"):
    return (tick, tick * 10000, phase) + tuple(range(-10, len(COLUMNS) - 13))


def test_docs_list_exactly_the_column_table():
    # docs/log.md's column table is generated from COLUMN_TABLE: name, unit and meaning, in order.
    with open(os.path.join(REPO, "docs", "log.md")) as f:
        text = f.read()
    start = "<!-- columns: generated from ev3bike/onboard/log.py COLUMN_TABLE -->\n"
    assert start in text, "docs/log.md lost its generated column table"
    table = text.split(start)[1].split("<!-- end columns -->")[0]
    assert table == markdown_table(), "docs/log.md is stale: paste markdown_table() between the markers"
    names = [line.split("|")[1].strip().strip("`") for line in table.splitlines()[2:]]
    assert tuple(names) == COLUMNS
    assert [c[0] for c in COLUMN_TABLE] == list(COLUMNS) and len(set(COLUMNS)) == len(COLUMNS)
    assert all(unit and meaning for _name, unit, meaning in COLUMN_TABLE)


def test_the_row_format_follows_the_table_by_name(tmp_path):
    values = dict((name, i) for i, name in enumerate(COLUMNS))
    values["phase"] = "run"
    log = LogWriter.create(str(tmp_path), [], flush_every=1)
    log.row(row_values(values))
    log.close()
    df = pd.read_csv(log.path, comment="#")
    for name in COLUMNS:
        assert df[name][0] == values[name], name
    with pytest.raises(KeyError, match="not a log column: bogus"):
        row_values(dict(values, bogus=1))
    del values["tick"]
    with pytest.raises(KeyError, match="tick"):
        row_values(values)


def test_a_log_is_never_overwritten(tmp_path):
    when = time.mktime((2026, 12, 13, 4, 5, 6, 0, 0, -1))
    paths = []
    for _ in range(3):
        log = LogWriter.create(str(tmp_path), [("k", "v")], when=when)
        log.close("end", "reason=test")
        paths.append(os.path.basename(log.path))
    assert paths == ["ride-20261213-040506.csv", "ride-20261213-040506-2.csv", "ride-20261213-040506-3.csv"]
    with open(os.path.join(str(tmp_path), paths[0])) as f:
        assert f.readline() == "# ev3bike-log/1\n"


def test_header_rows_comments_and_pandas(tmp_path):
    log = LogWriter.create(str(tmp_path), [("backend", "fake"), ("gains", "a\nb.yaml")], flush_every=1000)
    for k in range(250):
        log.row(_row(k, "calibrate" if k < 100 else "run"))
        if k == 99:
            log.comment("calibration", "gyro_offset_dps=0.5 kick_zero_deg=-4")
    log.close("end", "reason=obstacle ticks=250")
    with open(log.path) as f:
        lines = f.read().splitlines()
    assert lines[0] == "# ev3bike-log/1" and "# gains: a b.yaml" in lines
    assert lines[-1] == "# end: reason=obstacle ticks=250"
    assert lines.index("# calibration: gyro_offset_dps=0.5 kick_zero_deg=-4") == lines.index("99," + ",".join(
        str(v) for v in _row(99, "calibrate")[1:])) + 1
    df = pd.read_csv(log.path, comment="#")
    assert tuple(df.columns) == COLUMNS and len(df) == 250
    assert list(df.phase.unique()) == ["calibrate", "run"]
    numeric = [c for c in COLUMNS if c != "phase"]
    assert all(str(df[c].dtype).startswith("int") for c in numeric)


def test_rows_reach_the_file_every_flush_every_rows(tmp_path):
    log = LogWriter.create(str(tmp_path), [], flush_every=100)
    size = os.path.getsize(log.path)
    for k in range(99):
        log.row(_row(k))
    assert os.path.getsize(log.path) == size          # still in memory
    log.row(_row(99))
    with open(log.path) as f:
        assert len([l for l in f if not l.startswith("#")]) == 101   # column line + 100 rows
    log.close()
    log.close()       # twice is fine


def test_the_inline_row_of_the_ride_writes_what_row_writes(tmp_path):
    # Ride._tick does row()'s work inline (append to log.rows, due() once len(rows) >= mark):
    # the file must be the same, flushes included.
    by_row = LogWriter.create(str(tmp_path / "a"), [("k", "v")], flush_every=7, when=0)
    inline = LogWriter.create(str(tmp_path / "b"), [("k", "v")], flush_every=7, when=0)
    rows = inline.rows
    for k in range(30):
        by_row.row(_row(k))
        rows.append(ROW_FORMAT % _row(k))
        if len(rows) >= inline.mark:
            inline.due()
        assert os.path.getsize(inline.path) == os.path.getsize(by_row.path)   # flushed alike
    by_row.close("end", "x")
    inline.close("end", "x")
    with open(by_row.path) as a, open(inline.path) as b:
        assert a.read() == b.read()


def test_header_values_with_any_kind_of_space_are_quoted_and_read_back():
    # str.isspace's characters, not only ' ': a tab, a no-break space, a file separator
    items = [("a", "x\ty"), ("b", "x\u00a0y"), ("c", "x\x1cy"), ("d", "plain-1.yaml")]
    text = pairs(items)
    assert 'a="x\ty"' in text and 'b="x\u00a0y"' in text and 'c="x\x1cy"' in text and "d=plain-1.yaml" in text
    assert parse_pairs(text) == dict(items)


CHILD = r"""
import sys, time
sys.path.insert(0, {tests!r})
from ev3bike.onboard.log import LogWriter, COLUMNS
log = LogWriter.create({dir!r}, [("backend", "child")], flush_every=100)
k = 0
while True:
    log.row((k, k, "run") + tuple(range(len(COLUMNS) - 3)))
    k += 1
    if k == 250:
        print("flushed", flush=True)
    time.sleep(0.0005)
"""


def test_sigkill_leaves_a_log_readable_up_to_its_last_flush(tmp_path, spawn):
    code = CHILD.format(tests=os.path.dirname(__file__), dir=str(tmp_path))
    child = spawn([sys.executable, "-c", code])
    assert child.proc.stdout.readline().strip() == "flushed"
    time.sleep(0.05)
    child.signal(signal.SIGKILL)
    status, _out, _err = child.finish(timeout_s=10)
    assert status == -signal.SIGKILL
    (name,) = os.listdir(str(tmp_path))
    path = os.path.join(str(tmp_path), name)
    with open(path, "rb") as f:
        data = f.read()
    assert data.endswith(b"\n")            # ends on a whole row
    df = pd.read_csv(path, comment="#")
    assert len(df) >= 200 and len(df) % 100 == 0
    assert list(df.tick) == list(range(len(df)))
    with open(path) as f:
        rows = [r for r in csv.reader(l for l in f if not l.startswith("#"))]
    assert all(len(r) == len(COLUMNS) for r in rows)


def test_the_readers_name_only_columns_of_the_table():
    # The lab's and the replay's column names come from the same table: a renamed column breaks here,
    # not in a lab run on a user's log.
    from ev3bike.logs import REQUIRED
    from ev3bike.view.ridelog import NEEDED, OPTIONAL
    for name in REQUIRED + NEEDED + OPTIONAL:
        assert name in COLUMNS, name


@pytest.mark.parametrize("drop", [(), ("steer_latency_us",), ("steer_latency_us", "duration_us", "late_us", "overruns")])
def test_the_lab_and_the_replay_read_logs_with_and_without_the_newer_columns(tmp_path, drop):
    # A log from before a column existed lacks it; readers look columns up by name.
    from ev3bike.logs import read_log
    from ev3bike.view.ridelog import as_ride
    names = [c for c in COLUMNS if c not in drop]
    lines = ["# ev3bike-log/1", ",".join(names)]
    for k in range(300):
        values = dict((c, 0) for c in COLUMNS)
        values.update(tick=k, t_us=k * 10000, phase="calibrate" if k < 100 else "run", dist_mm=2550,
                      battery_mv=7900, kick_up=int(k >= 150), steer_pct=(k % 7) - 3, theta_urad=1000 * (k % 5))
        if "steer_latency_us" in COLUMNS:
            values["steer_latency_us"] = 2000 if k >= 150 else -1
        lines.append(",".join(str(values[c]) for c in names))
    lines.append("# end: reason=time_limit fault=0")
    path = tmp_path / "ride.csv"
    path.write_text("\n".join(lines) + "\n")
    log = read_log(str(path))
    assert len(log) == 300 and list(log["steer_pct"][:3]) == [-3, -2, -1]
    assert ("steer_latency_us" in log.columns) == ("steer_latency_us" in names)
    ride = as_ride(log)
    assert len(ride.phase) == 300
