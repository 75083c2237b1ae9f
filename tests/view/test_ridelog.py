import numpy as np
import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.logs import read_log
from ev3bike.view import motion_from_ride
from ev3bike.physics import load_params
from ev3bike.view.ridelog import Replay, read_ride


def test_reads_columns_phases_metadata_and_end(ride_log):
    ride = read_ride(ride_log)
    assert len(ride) == 800
    assert ride.columns["t_us"][1] - ride.columns["t_us"][0] == 10000
    assert list(dict.fromkeys(ride.phase)) == ["calibrate", "run", "stop"]
    assert ride.stop_reason == "time_limit"
    assert ride.end["ticks"] == "800"
    assert ride.meta["backend"].startswith("synthetic")
    assert ride.meta["calibration.kick_zero_deg"] == "-7"
    assert ride.missing == ()


def test_the_replay_reads_through_the_labs_reader(ride_log):
    # one reader for the project: the Replay holds the lab's RideLog and its arrays, not copies
    ride = read_ride(ride_log)
    lab = read_log(ride_log)
    assert type(ride.log) is type(lab)
    for name in ("t_us", "theta_urad", "delta_urad", "speed_mmps", "kick_deg"):
        assert ride.columns[name] is ride.log.columns[name]
        assert np.array_equal(ride.columns[name], lab.columns[name])
    # SI time and speed are the lab's, not a second conversion
    motion = motion_from_ride(ride, load_params("lego"))
    assert motion.t is ride.log.t_s and motion.speed is ride.log.speed_mps


def test_a_log_cut_off_mid_row_keeps_the_complete_rows(ride_log, tmp_path):
    text = open(ride_log).read()
    cut = text[:text.rindex("\n# end:")]          # no end line: the process was killed ...
    cut = cut[:cut.rindex("\n") + 15]              # ... in the middle of writing a row
    path = tmp_path / "cut.csv"
    path.write_text(cut)
    ride = read_ride(str(path))
    assert len(ride) == 799
    assert ride.stop_reason.startswith("none")
    assert any("cut off" in w for w in ride.log.warnings)


def _without(ride_log, tmp_path, column):
    lines = open(ride_log).read().split("\n")
    head = next(i for i, line in enumerate(lines) if line.startswith("tick,"))
    j = lines[head].split(",").index(column)
    out = []
    for i, line in enumerate(lines):
        if i >= head and line and not line.startswith("#"):
            cells = line.split(",")
            del cells[j]
            line = ",".join(cells)
        out.append(line)
    path = tmp_path / ("no-%s.csv" % column)
    path.write_text("\n".join(out))
    return str(path)


def test_a_missing_angle_column_is_named(ride_log, tmp_path):
    with pytest.raises(ConfigError, match="theta_urad"):
        read_ride(_without(ride_log, tmp_path, "theta_urad"))


def test_optional_columns_missing_read_as_zero(ride_log, tmp_path):
    ride = read_ride(_without(ride_log, tmp_path, "kick_deg"))
    assert ride.missing == ("kick_deg",)
    assert not ride.columns["kick_deg"].any()
    assert "kick_deg" not in ride.log.columns          # the lab's object is left as read


@pytest.mark.parametrize("text, words", [
    ("# only a comment\n", "no column header"),
    ("tick,t_us,phase\n0,0,run\n", "gyro_dps"),
])
def test_bad_logs_are_refused_with_the_reason(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=words):
        read_ride(str(path))


def test_missing_file_names_it(tmp_path):
    with pytest.raises(UserError, match="nope.csv: no such log file"):
        read_ride(str(tmp_path / "nope.csv"))


def test_a_lab_log_object_is_taken_as_it_is(ride_log):
    lab = read_log(ride_log)
    assert Replay(lab).log is lab
