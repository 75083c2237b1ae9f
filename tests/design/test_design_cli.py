"""``ev3bike design``: the JSON contract, the written file, the plot, and bad input as one line."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from design_reference import REPO, load_reference, rel_err
from ev3bike.cli import main
from ev3bike.design.schedule import DesignSettings, design_schedule
from ev3bike.physics import load_params


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_contract(tmp_path, capsys):
    out_file = str(tmp_path / "g.yaml")
    rc, out, err = run(["design", "lego", "--thesis", "--out", out_file, "--json"], capsys)
    assert rc == 0
    j = json.loads(out)                      # stdout is exactly one JSON object
    n = len(j["speeds"])
    assert j["speeds"] == sorted(j["speeds"]) and 0.531 in j["speeds"]
    for key, shape in [("K_lqr", (1, 4)), ("K", (1, 4)), ("L", (4, 2)), ("Ad", (4, 4)), ("Bd", (4, 1))]:
        assert len(j[key]) == n, key
        for m in j[key]:
            assert np.array(m).shape == shape, key
    assert j["out"] == out_file and j["stable"] is True and j["forced"] is False
    # the design speed's numbers are the thesis script's (reference-corrected.json, Octave)
    i = j["speeds"].index(0.531)
    ref = load_reference(0.531)
    assert rel_err(j["K"][i], ref["K_lqrd"]) < 1e-6
    assert rel_err(j["K_lqr"][i], ref["K_lqr"]) < 1e-6
    assert rel_err(j["L"][i], ref["L_kalman_dt_delayed"]) < 1e-6
    assert rel_err(j["Ad"][i], ref["Ad"]) < 1e-6
    assert rel_err(j["Bd"][i], np.array(ref["Bd"])[:, :1]) < 1e-6
    # the file holds the same numbers, exactly
    g = yaml.safe_load(open(out_file))
    assert [e["K"] for e in g["schedule"]] == [k[0] for k in j["K"]]
    assert [e["L"] for e in g["schedule"]] == j["L"]
    # the readable summary went to stderr, with every speed's closed-loop |eig|
    assert "wrote %s" % out_file in err
    for mags in j["closed_loop_abs_eig"]:
        assert "%.5f" % mags[0] in err


def test_single_speed_and_speed_list(tmp_path, capsys):
    rc, out, _ = run(["design", "lego", "--speed", "0.4", "--out", str(tmp_path / "a.yaml"), "--json"], capsys)
    assert rc == 0 and json.loads(out)["speeds"] == [0.4]
    rc, out, _ = run(["design", "lego", "--speeds", "0.6, 0.3,0.45", "--out", str(tmp_path / "b.yaml"),
                      "--json"], capsys)
    assert rc == 0 and json.loads(out)["speeds"] == [0.3, 0.45, 0.6]


def test_default_output_path_is_gains_name_yaml(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, out, _ = run(["design", "lego", "--thesis", "--speed", "0.531"], capsys)
    assert rc == 0
    assert os.path.exists(tmp_path / "gains" / "lego.yaml")
    assert "wrote gains/lego.yaml" in out
    assert "0.97763" in out        # max |eig(Ad - Bd K)| at 0.531 m/s (reference: closed_loop_eig_lqrd)


def test_refusal_and_force_from_the_command_line(tmp_path, capsys):
    path = tmp_path / "coarse.yaml"
    rc, out, err = run(["design", "lego", "--speeds", "0.05,5", "--out", str(path)], capsys)
    assert rc != 0 and not path.exists()
    assert len(err.strip().splitlines()) == 1 and "2.525 m/s" in err and "--force" in err
    rc, out, err = run(["design", "lego", "--speeds", "0.05,5", "--out", str(path), "--force"], capsys)
    assert rc == 0 and "FORCED" in out
    assert yaml.safe_load(path.read_text())["provenance"]["forced"] is True


def test_plot_writes_a_png(tmp_path, capsys):
    png = tmp_path / "eig.png"
    rc, out, _ = run(["design", "lego", "--out", str(tmp_path / "g.yaml"), "--plot", str(png)], capsys)
    assert rc == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000


def test_plot_curves_are_the_eigenvalues():
    """The plotted open loop is eig(A(v)); the closed loop is log(eig(Ad - Bd K))/Ts of the lqrd design."""
    from ev3bike.design.plot import eigenvalue_curves
    s = design_schedule(load_params("lego"), [0.531], thesis=True)
    ol, cl = eigenvalue_curves(s, [0.531])
    ref = load_reference(0.531)   # open_loop_eig, closed_loop_eig_lqrd (Octave)
    assert rel_err(np.sort(ol[0].real), np.sort([e[0] for e in ref["open_loop_eig"]])) < 1e-6
    z = np.array([complex(a, b) for a, b in ref["closed_loop_eig_lqrd"]])
    assert rel_err(np.sort(cl[0].real), np.sort(np.log(np.abs(z)) / 0.01)) < 1e-6


@pytest.mark.parametrize("argv,fragment", [
    (["design", "nosuchbike"], "unknown parameter set"),
    (["design", "/nonexistent/bike.yaml"], "no such file"),
    (["design", "lego", "--speeds", "0.3,abc"], "--speeds"),
    (["design", "lego", "--speeds", "0.3,-1"], "--speeds"),
    (["design", "lego", "--speeds", ","], "--speeds"),
    (["design", "lego", "--speed", "nan"], "--speed"),
    (["design", "lego", "--speeds", "0.3,0.3"], "twice"),
    (["design", "benchmark"], "steer_motor"),
    (["design", "lego", "--speed", "0.3", "--speeds", "0.3,0.4"], "one or the other"),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, fragment):
    rc, out, err = run(argv + ["--out", str(tmp_path / "x.yaml")], capsys)
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err
    assert not (tmp_path / "x.yaml").exists()


def test_unwritable_output_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc, out, err = run(["design", "lego", "--speed", "0.531", "--out", str(blocker / "g.yaml")], capsys)
    assert rc != 0 and len(err.strip().splitlines()) == 1 and "cannot write the gains file" in err
    rc, out, err = run(["design", "lego", "--speed", "0.531", "--out", str(tmp_path)], capsys)
    assert rc != 0 and len(err.strip().splitlines()) == 1 and "is a directory" in err


def test_bad_input_through_the_console_script_has_no_traceback(tmp_path):
    """A real process: one line on stderr, non-zero exit, no traceback."""
    for argv in (["design", "lego", "--speeds", "fast"],):
        proc = subprocess.run([sys.executable, "-m", "ev3bike.cli"] + argv + ["--out", str(tmp_path / "x.yaml")],
                              capture_output=True, text=True, cwd=REPO, timeout=120)
        assert proc.returncode != 0
        assert "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_json_alone_writes_no_gains_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(["design", "lego", "--json"], capsys)
    assert rc == 0 and json.loads(out)["out"] is None
    assert not (tmp_path / "gains").exists()
    rc, out, err = run(["design", "lego"], capsys)       # without --json: gains/lego.yaml, as before
    assert rc == 0 and (tmp_path / "gains" / "lego.yaml").exists()


@pytest.mark.parametrize("flags,kind", [([], "lqr_current"), (["--current-estimate"], "lqr_current"),
                                        (["--prediction"], "lqr_delay"), (["--thesis"], "lqr")])
def test_each_law_flag_writes_its_law(tmp_path, capsys, flags, kind):
    """No flag is the current-estimate law (the default, gains/default.yaml); --current-estimate, kept for the
    commands written before, is the same file; --prediction the law on the prediction, --thesis the thesis's."""
    out = tmp_path / "g.yaml"
    rc, printed, err = run(["design", "lego", "--speed", "0.531", "--out", str(out)] + flags, capsys)
    assert rc == 0, err
    text = out.read_text()
    assert "controller: {kind: %s}" % kind in text and "controller %s" % kind in printed
    # the header's command writes the same law again: the default's needs no flag
    header = re.search(r"# Regenerate with:  ev3bike (.*)\n", text).group(1).split()
    assert header == (["design", "lego"] + [f for f in flags if f != "--current-estimate"]
                      + ["--speed", "0.531", "--out", str(out)])
    g = yaml.safe_load(text)["schedule"][0]
    assert ("M" in g) == (kind == "lqr_current") and ("K_u" in g) == (kind != "lqr")
    p = load_params("lego")
    want = design_schedule(p, [0.531], settings=DesignSettings.from_params(
        p, thesis=kind == "lqr", current=kind == "lqr_current")).designs[0]
    assert g["K"] == want.K.ravel().tolist()


@pytest.mark.parametrize("flags", [["--prediction", "--thesis"], ["--current-estimate", "--prediction"],
                                   ["--thesis", "--current-estimate"]])
def test_two_laws_are_refused_in_one_line(tmp_path, capsys, flags):
    rc, out, err = run(["design", "lego", "--speed", "0.531", "--out", str(tmp_path / "x.yaml")] + flags, capsys)
    lines = err.strip().splitlines()
    assert rc != 0 and len(lines) == 1 and "give one law" in lines[0] and flags[0] in lines[0], err
    assert not (tmp_path / "x.yaml").exists()
