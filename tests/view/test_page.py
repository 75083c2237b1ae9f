import base64
import hashlib
import json
import re

import numpy as np
import pytest

from ev3bike.cli import main
from ev3bike.errors import UserError
from ev3bike.physics import load_params
from ev3bike.view import PredictionOverlay, build_data, motion_from_ride, read_ride, render_html
from view_ridegen import write_ride


def page_data(path):
    text = open(path, encoding="utf-8").read()
    raw = re.search(r'<script type="application/json" id="ride-data">(.*?)</script>', text, re.S).group(1)
    return text, json.loads(raw)


def f32(b64):
    return np.frombuffer(base64.b64decode(b64), dtype="<f4")


def test_page_is_self_contained(ride_log, tmp_path):
    out = render_html(ride_log, "lego", str(tmp_path / "r.html"))
    text, data = page_data(out)
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=", text)   # nothing fetched
    assert "http://" not in text and "https://" not in text
    assert "@import" not in text
    assert data["format"] == "ev3bike-replay/1" and data["stopReason"] == "time_limit"


def test_page_carries_the_logged_motion(ride_log, tmp_path):
    out = render_html(ride_log, "lego", str(tmp_path / "r.html"))
    _, data = page_data(out)
    motion = motion_from_ride(read_ride(ride_log), load_params("lego"))
    assert f32(data["frames"]["theta"]) == pytest.approx(motion.theta, abs=1e-6)
    assert f32(data["frames"]["y"]) == pytest.approx(motion.y, abs=1e-6)
    assert [p[2] for p in data["phases"]] == ["calibrate", "run", "stop"]
    assert data["phases"][1][0] == pytest.approx(1.0)


def test_cli_writes_next_to_the_log_and_leaves_the_log_alone(ride_log, capsys):
    before = hashlib.sha256(open(ride_log, "rb").read()).hexdigest()
    assert main(["view", ride_log]) == 0
    assert hashlib.sha256(open(ride_log, "rb").read()).hexdigest() == before
    html_path = ride_log[:-4] + ".html"
    assert page_data(html_path)[1]["rows"] == 800
    assert "800 ticks" in capsys.readouterr().out


def test_cli_errors_are_one_line(ride_log, tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv: no such log file" in capsys.readouterr().err
    assert main(["view", ride_log, "--out", ride_log]) == 2
    assert "one of this command's inputs" in capsys.readouterr().err
    assert main(["view", ride_log, "--params", str(tmp_path / "nobike.yaml"), "--out", str(tmp_path / "x.html")]) == 2
    assert "nobike.yaml" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["view", ride_log, "--out", str(blocker / "x.html")]) == 2     # docs/outputs.md
    assert "cannot make the directory" in capsys.readouterr().err


def test_a_one_tick_log_still_makes_a_page(tmp_path):
    log = write_ride(tmp_path, duration_s=0.01, seed=4)
    data = build_data(log, "lego")
    assert data["rows"] == 1 and data["duration"] == 0.0


def test_a_log_without_kickstand_column_draws_no_kickstand(ride_log, tmp_path):
    lines = open(ride_log).read().split("\n")
    head = next(i for i, line in enumerate(lines) if line.startswith("tick,"))
    j = lines[head].split(",").index("kick_deg")
    rows = [",".join(c for k, c in enumerate(line.split(",")) if k != j)
            if i >= head and line and not line.startswith("#") else line for i, line in enumerate(lines)]
    path = tmp_path / "nokick.csv"
    path.write_text("\n".join(rows))
    data = build_data(str(path), "lego")
    assert data["missing"] == ["kick_deg"]
    assert not [p for p in data["scene"]["parts"] if p["g"] == "kickstand"]     # no kickstand data, none drawn
    assert [p for p in build_data(ride_log, "lego")["scene"]["parts"] if p["g"] == "kickstand"]


def test_a_long_ride_is_decimated_for_display_only(tmp_path):
    # 3 minutes at 100 Hz drawn with at most 5000 frames and 500 chart bins (the defaults,
    # 20000 and 1500, do the same for 10 minutes: ev3bike.view.benchmark measures that)
    log = write_ride(tmp_path, duration_s=180.0, seed=2)
    data = build_data(log, "lego", max_frames=5000, chart_buckets=500)
    assert data["rows"] == 18000
    assert data["framesShown"] <= 5000
    assert len(f32(data["frames"]["t"])) == data["framesShown"]
    assert f32(data["frames"]["t"])[-1] == pytest.approx(179.99)        # the end is kept
    assert len(f32(data["charts"]["lean"]["t"])) <= 1000
    ride = read_ride(log)
    lean = np.degrees(ride.columns["theta_urad"] * 1e-6)
    assert f32(data["charts"]["lean"]["v"]).max() == pytest.approx(lean.max(), abs=1e-4)


def test_overlay_of_a_prediction_and_of_a_second_log(ride_log, tmp_path):
    ride = read_ride(ride_log)
    t = ride.t_s
    pred = PredictionOverlay(t, 0.5 * ride.columns["theta_urad"] * 1e-6, ride.columns["delta_urad"] * 1e-6, label="model k=10")
    data = build_data(ride, "lego", overlay=pred, overlay_mode="side")
    assert data["overlay"]["label"] == "model k=10" and data["overlay"]["mode"] == "side"
    assert f32(data["overlay"]["frames"]["theta"]) == pytest.approx(0.5 * ride.columns["theta_urad"] * 1e-6, abs=1e-6)
    # the prediction rides the measured speed, so its path has the same length
    assert f32(data["overlay"]["frames"]["x"])[-1] == pytest.approx(f32(data["frames"]["x"])[-1], rel=0.01)
    other = write_ride(tmp_path, duration_s=6.0, steer_bias_rad=-0.02, seed=3)
    data = build_data(ride, "lego", overlay=other)
    assert f32(data["overlay"]["frames"]["y"])[-1] < 0 < f32(data["frames"]["y"])[-1]
    with pytest.raises(UserError, match="overlay mode"):
        build_data(ride, "lego", overlay=other, overlay_mode="mixed")


def test_the_labs_log_object_draws_the_same_page(real_ride_log):
    # ev3bike.lab reads logs with its own reader; the replay takes its RideLog as it is
    from ev3bike.logs import read_log
    mine, labs = build_data(real_ride_log, "lego"), build_data(read_log(real_ride_log), "lego")
    assert labs["frames"] == mine["frames"] and labs["stopReason"] == mine["stopReason"] == "obstacle"
