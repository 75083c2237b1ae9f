import pytest

from ev3bike.errors import UserError
from ev3bike.view.ridelog import read_ride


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


def test_a_log_cut_off_mid_row_keeps_the_complete_rows(ride_log, tmp_path):
    text = open(ride_log).read()
    cut = text[:text.rindex("\n# end:")]          # no end line: the process was killed ...
    cut = cut[:cut.rindex("\n") + 15]              # ... in the middle of writing a row
    path = tmp_path / "cut.csv"
    path.write_text(cut)
    ride = read_ride(str(path))
    assert len(ride) == 799
    assert ride.stop_reason.startswith("none")


@pytest.mark.parametrize("text, words", [
    ("# only a comment\n", "no CSV header"),
    ("tick,t_us,phase\n0,0,run\n", "theta_urad, delta_urad missing"),
    ("t_us,phase,theta_urad,delta_urad\n", "no rows"),
    ("t_us,phase,theta_urad,delta_urad\n0,run,1,x\n", "delta_urad"),
    ("t_us,phase,theta_urad,delta_urad\n0,run,1\n5,run,1,2\n", "3 values for 4 columns"),
])
def test_bad_logs_are_refused_with_the_reason(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=words):
        read_ride(str(path))


def test_missing_file_names_it(tmp_path):
    with pytest.raises(UserError, match="nope.csv: no such log file"):
        read_ride(str(tmp_path / "nope.csv"))


def test_optional_columns_missing_read_as_zero(tmp_path):
    path = tmp_path / "min.csv"
    path.write_text("t_us,phase,theta_urad,delta_urad\n0,run,0,0\n10000,run,1000,2000\n")
    ride = read_ride(str(path))
    assert "speed_mmps" in ride.missing and ride.columns["speed_mmps"].tolist() == [0, 0]
