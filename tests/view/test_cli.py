"""``ev3bike view LOG`` picks the bike the ride's gains were designed for (``# gains_provenance:``)."""
import json
import os
import re
import shutil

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
