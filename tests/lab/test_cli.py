"""The lab's commands end to end on a ride of the real runtime with a hidden dead zone."""
import os

import numpy as np
import pytest
import yaml

from ev3bike.testing import rides as ridegen
from ev3bike.cli import main
from ev3bike.lab.compare import compare
from ev3bike.logs import read_log
from ev3bike.physics.model import load_model


@pytest.fixture(scope="module")
def deadzone_ride(ride_dir):
    return ridegen.runtime_ride(ride_dir, ("deadzone:width=0.08",), seed=21, duration_s=25.0, amplitude=0.1)


@pytest.mark.slow
def test_compare_add_compare_report(deadzone_ride, tmp_path, capsys):
    assert main(["lab", "compare", deadzone_ride, "--plots", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    assert "free-run simulation is not a valid comparison" in out
    assert "10-step" in out and "innovations" in out and "Ljung-Box" in out
    assert len(os.listdir(str(tmp_path / "plots"))) == 3

    assert main(["lab", "diagnose", deadzone_ride, "--effect", "deadzone", "--effect", "gain", "--effect", "lag"]) == 0
    out = capsys.readouterr().out
    assert "verdict: missing effect: deadzone" in out
    assert "steer reversal" in out and "battery below median" in out
    assert "999" not in out and "inf" not in out           # no sentinel shown for a z or an error

    new = str(tmp_path / "dz.yaml")
    assert main(["lab", "add", deadzone_ride, "--effect", "deadzone", "--out", new]) == 0
    data = yaml.safe_load(open(new))
    assert data["format"] == "ev3bike-model/1" and data["effects"][0]["name"] == "deadzone"
    assert data["effects"][0]["width"] == pytest.approx(0.08, rel=0.25)
    assert data["fit"]["deadzone"]["stderr"] > 0

    log = read_log(deadzone_ride)
    before = compare(log, load_model("lego"))
    after = compare(log, load_model(new))
    for k in (5, 10, 25):
        assert after.fit[k][0] > before.fit[k][0] + 5          # the steer fit rises at every horizon

    # the simulated bike reads the same model file
    from ev3bike.sim.backend import load_model as fake_load_model
    params, effects = fake_load_model(new)
    assert [e.name for e in effects] == ["deadzone"]

    assert main(["lab", "report", deadzone_ride, "--model", "lego", "--model", new,
                 "--out", str(tmp_path / "rep"), "--no-diagnose"]) == 0
    text = open(str(tmp_path / "rep" / "report.html")).read()
    assert "nominal+deadzone" in text and "adding deadzone cut the held-out 10-step error" in text
    assert text.count("data:image/png;base64,") == 4     # overlay, residuals, one residual-test figure per model


def test_bad_input_is_one_line(tmp_path, capsys, deadzone_ride):
    assert main(["lab", "compare", str(tmp_path / "none.csv")]) == 2
    assert "no such log file" in capsys.readouterr().err
    assert main(["lab", "add", deadzone_ride, "--effect", "nosuch", "--out", str(tmp_path / "x.yaml")]) == 2
    assert "unknown effect" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: ev3bike-model/1\neffects:\n- {name: lag, tau_s: 9}\n")
    assert main(["lab", "compare", deadzone_ride, "--model", str(bad)]) == 2
    assert "tau_s" in capsys.readouterr().err


def test_python_face(deadzone_ride):
    from ev3bike.lab import EffectEstimator, compare as lab_compare
    log = read_log(deadzone_ride)
    est = EffectEstimator("deadzone").fit(log, load_model("lego"))
    assert est.value_ == pytest.approx(0.08, rel=0.25) and est.stderr_ > 0
    nominal = float(np.mean(lab_compare(log, load_model("lego"), horizons=(1, 10)).fit[10]))
    assert est.score(log) > nominal
    assert est.predict(log).yhat[10].shape == (len(log), 2)


def test_one_effect_syntax_everywhere(tmp_path, capsys, deadzone_ride):
    # name:param=value, as the ride's --effect: lab add adds it as given ...
    out = str(tmp_path / "given.yaml")
    assert main(["lab", "add", deadzone_ride, "--effect", "deadzone:width=0.05", "--out", out]) == 0
    assert "as given (not fitted)" in capsys.readouterr().out
    assert yaml.safe_load(open(out))["effects"] == [{"name": "deadzone", "width": 0.05}]
    assert [e.values for e in load_model(out).effects] == [{"width": 0.05}]
    # ... and diagnose, which fits every candidate, says in one line to give the name
    assert main(["lab", "diagnose", deadzone_ride, "--effect", "deadzone:width=0.05"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give the name only (--effect deadzone)" in err
    assert main(["lab", "diagnose", deadzone_ride, "--effect", "nosuch"]) == 2
    assert "unknown effect" in capsys.readouterr().err


def test_several_logs_and_the_latest(tmp_path, capsys, monkeypatch, deadzone_ride):
    import shutil
    logs = tmp_path / "logs"
    logs.mkdir()
    older, newer = str(logs / "ride-20261201-100000.csv"), str(logs / "ride-20261201-090000.csv")
    shutil.copy(deadzone_ride, older)
    shutil.copy(deadzone_ride, newer)
    os.utime(older, (1e9, 1e9))                  # written first, though its name sorts last
    monkeypatch.chdir(tmp_path)
    # logs/ride-*.csv as the shell expands it: compare and view take each in turn
    assert main(["lab", "compare", older, newer]) == 0
    out = capsys.readouterr().out
    assert out.count("model nominal on") == 2 and older in out and newer in out
    assert main(["view", older, newer]) == 0
    assert (logs / "ride-20261201-100000.html").exists() and (logs / "ride-20261201-090000.html").exists()
    capsys.readouterr()
    # a command that reads one log says so in one line
    assert main(["lab", "diagnose", older, newer]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "reads one log, got 2" in err and "'latest'" in err
    # 'latest' and a folder: the newest ride in logs/
    from ev3bike.logpaths import resolve_log
    assert resolve_log("latest") == os.path.join("logs", "ride-20261201-090000.csv")
    assert resolve_log(str(logs)) == newer
    assert main(["view", "latest", "--out", "latest.html"]) == 0
    assert "ride-20261201-090000.csv" in capsys.readouterr().out
    monkeypatch.chdir(tmp_path / "logs")
    assert main(["lab", "compare", "latest"]) == 2
    assert "logs: no ride log (ride-*.csv) in it; record one first (python3 -m ev3bike --once)" \
        in capsys.readouterr().err
