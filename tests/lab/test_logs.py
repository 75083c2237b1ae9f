"""The log reader on what users really produce, starting from a ride of the real runtime."""
import numpy as np
import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.logs import read_log


def _lines(path):
    with open(path) as f:
        return f.read().split("\n")


def test_reads_runtime_log(nominal_ride):
    log = read_log(nominal_ride)
    assert log.warnings == []
    assert abs(log.dt_s - 0.01) < 1e-6
    segs = log.segments()
    assert len(segs) == 1 and segs[0][1] - segs[0][0] > 3000     # ~35 s with the kickstand up
    assert set(np.unique(log.phase)) <= {"calibrate", "run", "stop"}


def test_last_line_cut_off(nominal_ride, tmp_path):
    text = open(nominal_ride).read()
    body = text[:text.rindex("\n# end")]          # a crash: no end line ...
    cut = body[:-7]                               # ... and the last row cut mid-number
    p = tmp_path / "cut.csv"
    p.write_text(cut)
    log = read_log(str(p))
    full = read_log(nominal_ride)
    assert len(log) == len(full) - 1
    assert any("cut off" in w for w in log.warnings)


def test_missing_column_named(nominal_ride, tmp_path):
    lines = _lines(nominal_ride)
    i = next(k for k, l in enumerate(lines) if l.startswith("tick,"))
    cols = lines[i].split(",")
    j = cols.index("battery_mv")
    out = [l if l.startswith("#") or not l else ",".join(c for n, c in enumerate(l.split(",")) if n != j)
           for l in lines]
    p = tmp_path / "nocol.csv"
    p.write_text("\n".join(out))
    with pytest.raises(ConfigError) as exc:
        read_log(str(p))
    assert "battery_mv" in str(exc.value)


def test_time_not_monotonic_splits_segments(nominal_ride, tmp_path):
    lines = _lines(nominal_ride)
    rows = [k for k, l in enumerate(lines) if l and not l.startswith("#") and not l.startswith("tick")]
    k = rows[len(rows) // 2]
    fields = lines[k].split(",")
    fields[1] = str(int(fields[1]) - 500000)      # the clock jumps back half a second
    lines[k] = ",".join(fields)
    p = tmp_path / "back.csv"
    p.write_text("\n".join(lines))
    log = read_log(str(p))
    assert any("not monotonic" in w for w in log.warnings)
    assert len(log.segments()) == 2
    for a, b in log.segments():
        assert np.all(np.diff(log["t_us"][a:b]) > 0)


def test_ride_that_ended_in_a_fall(ride_dir):
    from ev3bike.testing import rides as ridegen
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.physics.model import nominal_model
    path = ridegen.runtime_ride(ride_dir, ("saturation:limit=0.02",), seed=5, duration_s=20.0)
    log = read_log(path)
    assert log.ended_in_fall()
    with pytest.raises(UserError) as exc:
        diagnose(log, nominal_model())
    assert "too little free riding" in str(exc.value)


def test_missing_file():
    with pytest.raises(UserError):
        read_log("/nonexistent/ride.csv")


def _same(a, b):
    assert list(a.columns) == list(b.columns)
    for name in a.columns:
        assert a[name].dtype == b[name].dtype, name
        assert np.array_equal(a[name], b[name]), name
    assert a.warnings == b.warnings and a.meta == b.meta and a.comments == b.comments


def test_fast_path_equals_row_loop_on_a_ride(nominal_ride):
    from ev3bike import logs
    lines = _lines(nominal_ride)[:-1]
    assert logs._parse_fast(lines, False) is not None      # the fast path itself, not its fallback
    _same(read_log(nominal_ride), read_log(nominal_ride, fast=False))


@pytest.mark.parametrize("cut", [7, 1, 0])
def test_fast_path_equals_row_loop_on_a_cut_last_line(nominal_ride, tmp_path, cut):
    from ev3bike import logs
    text = open(nominal_ride).read()
    body = text[:text.rindex("\n# end")]          # no end line; cut mid-number, after a digit, or whole
    p = tmp_path / "cut.csv"
    p.write_text(body[:len(body) - cut])         # 1: "...,1," an empty last field
    assert logs._parse_fast(_lines(str(p)), True) is not None
    fast, slow = read_log(str(p)), read_log(str(p), fast=False)
    _same(fast, slow)
    assert any("cut off" in w for w in fast.warnings) == (cut > 0)


@pytest.mark.parametrize("damage", ["1,,2", "1.5", " 7", "-", "+3", "\"4\"", "run", "99999999999999999999"])
def test_a_damaged_cell_goes_to_the_row_loop(nominal_ride, tmp_path, damage):
    lines = _lines(nominal_ride)
    rows = [k for k, l in enumerate(lines) if l and not l.startswith("#") and not l.startswith("tick")]
    k = rows[len(rows) // 3]
    fields = lines[k].split(",")
    fields[4] = damage                            # steer_deg
    lines[k] = ",".join(fields)
    p = tmp_path / "damaged.csv"
    p.write_text("\n".join(lines))
    try:
        slow = read_log(str(p), fast=False)
    except ConfigError as exc:
        with pytest.raises(ConfigError) as fast_exc:
            read_log(str(p))
        assert str(fast_exc.value) == str(exc)
        return
    _same(read_log(str(p)), slow)
