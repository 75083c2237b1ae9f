"""``ev3bike view LOG`` picks the bike the ride's gains were designed for (``# gains_provenance:``)."""
import json
import os
import re
import shutil

import pytest

from ev3bike.cli import main
from ev3bike.physics import load_params
from ev3bike.physics.params import DATA_DIR
from view_ridegen import write_ride


def page_params(path):
    text = open(path, encoding="utf-8").read()
    data = json.loads(re.search(r'id="ride-data">(.*?)</script>', text, re.S).group(1))
    return data["params"], data["scene"]


def provenance(params, sha):
    # the runtime's line (ev3bike.onboard.statemachine): sorted key=value pairs of the gains' provenance
    return "R=1.0 design_speed_mps=5.0 forced=False params=%s params_sha256=%s tool=ev3bike 0.1.0" % (params, sha)


def test_the_bike_named_in_the_log_is_drawn(tmp_path, capsys):
    bench = load_params("benchmark")
    log = write_ride(tmp_path, duration_s=3.0, provenance=provenance("benchmark", bench.sha256))
    out = str(tmp_path / "r.html")
    assert main(["view", log, "--out", out]) == 0
    name, scene = page_params(out)
    assert name == "benchmark"
    assert main(["view", log, "--params", "lego", "--out", str(tmp_path / "l.html")]) == 0
    lego, lego_scene = page_params(str(tmp_path / "l.html"))
    assert lego == "lego" and scene != lego_scene       # --params still wins, and it is another bike
    err = capsys.readouterr().err
    assert "warning" not in err and "note" not in err


def test_a_changed_parameters_file_is_drawn_with_a_warning(tmp_path, capsys):
    mine = tmp_path / "mybike.yaml"
    shutil.copy(os.path.join(DATA_DIR, "benchmark.yaml"), mine)
    logged_sha = load_params(str(mine)).sha256
    log = write_ride(tmp_path, duration_s=3.0, provenance=provenance(str(mine), logged_sha))
    mine.write_text(mine.read_text() + "\n# edited after the ride\n")
    out = str(tmp_path / "r.html")
    assert main(["view", log, "--out", out]) == 0
    assert page_params(out)[0] == load_params(str(mine)).name
    err = capsys.readouterr().err
    assert "changed since the ride" in err and logged_sha[:12] in err


def test_an_absent_parameters_file_falls_back_to_lego_with_a_note(tmp_path, capsys):
    log = write_ride(tmp_path, duration_s=3.0, provenance=provenance(str(tmp_path / "gone.yaml"), "0" * 64))
    out = str(tmp_path / "r.html")
    assert main(["view", log, "--out", out]) == 0
    assert page_params(out)[0] == "lego"
    err = capsys.readouterr().err
    assert "gone.yaml" in err and "not here" in err and "lego" in err


def test_a_log_naming_no_parameters_draws_lego_with_a_note(ride_log, tmp_path, capsys):
    out = str(tmp_path / "r.html")
    assert main(["view", ride_log, "--out", out]) == 0
    assert page_params(out)[0] == "lego"
    assert "names no parameters" in capsys.readouterr().err


def test_the_labs_prediction_is_overlaid(real_ride_log, tmp_path, capsys):
    import base64

    import numpy as np

    from ev3bike.logs import read_log
    from ev3bike.physics.model import load_model
    from ev3bike.lab.predict import predict

    def f32(b64):
        return np.frombuffer(base64.b64decode(b64), dtype="<f4")

    out = str(tmp_path / "p.html")
    assert main(["view", real_ride_log, "--prediction", "lego", "--horizon", "10", "--out", out]) == 0
    data = json.loads(re.search(r'id="ride-data">(.*?)</script>', open(out).read(), re.S).group(1))
    over = data["overlay"]
    assert "10-step" in over["label"] and over["mode"] == "ghost"
    # the orange bike steers as the lab predicts it 10 ticks ahead, on the ticks it predicts
    log = read_log(real_ride_log)
    pred = predict(log, load_model("lego"), horizons=(10,))
    steer, lean = pred.yhat[10][:, 0], pred.lean[10]
    known = np.isfinite(steer)
    assert 100 < known.sum() < len(log)
    assert f32(over["frames"]["delta"]) == pytest.approx(steer[known], abs=1e-6)
    assert f32(over["frames"]["theta"]) == pytest.approx(lean[known], abs=1e-6)
    assert f32(over["frames"]["t"]) == pytest.approx(log.t_s[known], abs=1e-5)
    # not the measured steer nor the brick's lean estimate; both curves on the charts
    assert np.max(np.abs(steer[known] - log["delta_urad"][known] * 1e-6)) > 1e-3
    assert np.max(np.abs(lean[known] - log["theta_urad"][known] * 1e-6)) > 1e-4
    assert "lean" in over["charts"] and "steer" in over["charts"]
    # its path starts where the run is at its first predicted tick
    i0 = np.flatnonzero(known)[0]
    t, x = f32(data["frames"]["t"]), f32(data["frames"]["x"])
    assert f32(over["frames"]["x"])[0] == pytest.approx(np.interp(log.t_s[i0], t, x), abs=2e-3)
    capsys.readouterr()


def test_prediction_input_errors_are_one_line(real_ride_log, tmp_path, capsys):
    out = str(tmp_path / "p.html")
    assert main(["view", real_ride_log, "--prediction", "lego", "--horizon", "0", "--out", out]) == 2
    assert "--horizon" in capsys.readouterr().err
    assert main(["view", real_ride_log, "--prediction", "lego", "--horizon", "100000", "--out", out]) == 2
    assert "predicts nothing 100000 ticks ahead" in capsys.readouterr().err
    assert main(["view", real_ride_log, "--prediction", "lego", "--overlay", real_ride_log, "--out", out]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert main(["view", real_ride_log, "--prediction", str(tmp_path / "nomodel.yaml"), "--out", out]) == 2
    assert "nomodel.yaml" in capsys.readouterr().err
