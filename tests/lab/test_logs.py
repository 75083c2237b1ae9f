"""The log reader on what users really produce, starting from a ride of the real runtime."""
import numpy as np
import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.lab.logs import read_log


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
    import lab_ridegen as ridegen
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.lab.model import nominal_model
    path = ridegen.runtime_ride(ride_dir, ("saturation:limit=0.02",), seed=5, duration_s=20.0)
    log = read_log(path)
    assert log.ended_in_fall()
    with pytest.raises(UserError) as exc:
        diagnose(log, nominal_model())
    assert "too little free riding" in str(exc.value)


def test_missing_file():
    with pytest.raises(UserError):
        read_log("/nonexistent/ride.csv")
