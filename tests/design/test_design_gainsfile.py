"""The gains file: schema of docs/architecture.md, exact round trip, committed default up to date."""
import os
import re

import numpy as np
import pytest
import yaml

from design_reference import REPO
from ev3bike import __version__
from ev3bike.cli import main
from ev3bike.design.gainsfile import FORMAT, render_gains, write_gains, yaml_float
from ev3bike.design.schedule import design_schedule
from ev3bike.errors import UserError
from ev3bike.physics import load_params

DEFAULT = os.path.join(REPO, "gains", "default.yaml")
# The committed files regenerated here, the command in each one's header and the law it writes. gains/default.yaml
# (`ev3bike design lego --tune`, lqr_current_by_latency) is not among them: its drift check is the tuning's own,
# every entry searched again (tests/design/test_design_default_gains.py, slow), not a second 3-min --tune here; its
# text is checked there too, rendered from its own numbers (no search).
COMMITTED = [
    ("thesis.yaml", ["design", "lego", "--thesis", "--out", "gains/thesis.yaml"], "lqr"),
    ("delay.yaml", ["design", "lego", "--prediction", "--out", "gains/delay.yaml"], "lqr_delay"),
]


@pytest.fixture(scope="module")
def schedule():
    return design_schedule(load_params("lego"))


@pytest.mark.parametrize("x", [0.0, 1.0, -2.5, 1e-07, 5e-05, 9.999999999999999e-06, 1e22, -3e-300,
                               0.1 + 0.2, 2.0 ** -1074, 1.7976931348623157e308, 123456789.0])
def test_yaml_float_reads_back_bit_for_bit(x):
    text = yaml_float(x)
    back = yaml.safe_load("v: " + text)["v"]
    assert isinstance(back, float), (text, back)   # PyYAML reads "1e-07" as a string
    assert back == x


@pytest.mark.parametrize("x", [float("nan"), float("inf")])
def test_yaml_float_refuses_non_finite(x):
    with pytest.raises(UserError):
        yaml_float(x)


def test_round_trip_is_exact(schedule, tmp_path):
    path = str(tmp_path / "g.yaml")
    write_gains(path, schedule, command="ev3bike design lego --out g.yaml")
    with open(path) as handle:
        g = yaml.safe_load(handle)
    assert g["format"] == FORMAT
    assert g["sample_time_s"] == schedule.settings.sample_time_s
    assert g["output_matrix"] == schedule.designs[0].C.tolist()
    assert [e["speed_mps"] for e in g["schedule"]] == schedule.speeds
    for entry, d in zip(g["schedule"], schedule.designs):
        assert entry["K"] == d.K.ravel().tolist()
        assert entry["Ad"] == d.Ad.tolist()
        assert entry["Bd"] == d.Bd.ravel().tolist()
        assert entry["L"] == d.L.tolist()
        assert entry["closed_loop_max_abs_eig"] == d.closed_loop_max_abs_eig
        assert entry["K_u"] == d.K_u and entry["Bd_prev"] == d.Bd_prev.ravel().tolist()
        assert set(entry) == {"speed_mps", "K", "Ad", "Bd", "L", "closed_loop_max_abs_eig", "K_u", "Bd_prev"}
    prov = g["provenance"]
    p = schedule.params
    assert prov["tool"] == "ev3bike " + __version__
    assert prov["params"] == p.source and prov["params_sha256"] == p.sha256
    assert re.match(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$", prov["date"])
    assert prov["Q"] == schedule.settings.Q.tolist()
    assert prov["R"] == float(schedule.settings.R[0, 0])
    assert prov["Qn"] == schedule.settings.Qn.tolist()
    assert prov["Rn"] == schedule.settings.Rn.tolist()
    assert prov["forced"] is False
    assert prov["design_speed_mps"] == 0.531


def test_documented_sections_and_defaults(schedule):
    """machine / hardware / excitation at the defaults of docs/architecture.md (the schema's example)."""
    g = yaml.safe_load(render_gains(schedule, date="2000-01-01T00:00:00Z"))
    assert list(g) == ["format", "provenance", "sample_time_s", "controller", "output_matrix", "schedule",
                       "machine", "hardware", "excitation"]
    assert g["controller"] == {"kind": schedule.settings.kind}
    assert g["machine"] == {
        "calibrate_s": 3.0, "kick_down_pct": 20, "kick_stall_ticks": 20, "kick_up_deg": 30,
        "kick_up_speed_mps": 0.30, "kick_down_speed_mps": 0.22, "drive_pct": 90, "steer_cutoff_deg": 200,
        "obstacle_cm": 40, "time_limit_s": 10.0, "stop_ramp_s": 1.0, "fall_lean_deg": 45,
        "overrun_limit": 10, "slow_read_every": 10}
    assert g["hardware"] == {
        "steer": {"port": "outA", "sign": 1, "gear": 1.0},
        "drive": {"port": "outB", "sign": 1, "wheel_radius_m": 0.041},
        "kickstand": {"port": "outD", "sign": 1},
        "gyros": [{"port": "in2", "sign": 1}],
        "ultrasonic": {"port": "in4"}}
    assert g["excitation"] == {"kind": "none"}


def test_every_key_line_has_a_comment(schedule):
    """Hand-editable: every mapping key outside the numeric schedule rows carries a comment."""
    text = render_gains(schedule, date="2000-01-01T00:00:00Z")
    body = text.split("\nschedule:")[0] + "\n" + text.split("\nmachine:")[1]
    for line in body.splitlines():
        if re.match(r"^\s*[a-z_]+:", line):
            assert "#" in line, line


def _normalised(text):
    text = re.sub(r'(?m)^(  date: )"[^"]*"', r'\1"<date>"', text)
    text = re.sub(r'(?m)^(  tool: )"[^"]*"', r'\1"<tool>"', text)
    # The model's hash is of the matrices' text, whose last digits follow the numbers (below); the
    # loader's own tests check that a file's hash matches its matrices.
    return re.sub(r'(?m)^(  model_sha256: )"[0-9a-f]*"', r'\1"<sha256>"', text)


#: a number as the writer prints it (yaml_float, integers), not inside a word
_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?(?![\w.])")

#: How far a regenerated number may sit from the committed one and still be the same design: the
#: Riccati and discretisation results change in their last digits (about 1e-13 relative) with the
#: numpy/scipy release and the LAPACK build, while a change to the model or the design moves them by
#: far more than 1e-9.
DRIFT_RTOL, DRIFT_ATOL = 1e-9, 1e-12


def _text_and_numbers(text):
    """The file with every number replaced by ``#``, and the numbers in order."""
    text = _normalised(text)
    return _NUMBER.sub("#", text), [float(m) for m in _NUMBER.findall(text)]


def test_drift_check_sees_a_changed_number_and_a_changed_word():
    """The drift comparison below ignores only the last digits: it sees a design change and an edit."""
    with open(DEFAULT) as handle:
        committed = handle.read()
    words, numbers = _text_and_numbers(committed)
    assert len(numbers) > 100
    k0 = re.search(r"K: \[(-?[\d.e-]+)", committed).group(1)
    nudged = committed.replace(k0, repr(float(k0) * (1 + 1e-6)), 1)
    assert not np.allclose(_text_and_numbers(nudged)[1], numbers, rtol=DRIFT_RTOL, atol=DRIFT_ATOL)
    last_digit = committed.replace(k0, repr(float(k0) * (1 + 1e-13)), 1)
    assert np.allclose(_text_and_numbers(last_digit)[1], numbers, rtol=DRIFT_RTOL, atol=DRIFT_ATOL)
    assert _text_and_numbers(committed.replace("# the law", "# a law", 1))[0] != words


@pytest.mark.parametrize("name,command,kind", COMMITTED)
def test_committed_gains_files_are_up_to_date(tmp_path, monkeypatch, capsys, name, command, kind):
    """Regenerate gains/default.yaml (the current-estimate design), gains/thesis.yaml (the thesis's) and
    gains/delay.yaml (the law on the prediction, the default before) with the command in their headers; only
    date and tool version may differ, and the numbers' last digits (DRIFT_RTOL: another BLAS or LAPACK)."""
    with open(os.path.join(REPO, "gains", name)) as handle:
        committed = handle.read()
    assert "# Regenerate with:  ev3bike " + " ".join(command) + "\n" in committed
    assert "controller: {kind: %s}" % kind in committed
    monkeypatch.chdir(tmp_path)
    assert main(command) == 0
    capsys.readouterr()
    with open(tmp_path / "gains" / name) as handle:
        fresh = handle.read()
    message = ("gains/%s has drifted from the model: run `ev3bike %s` from the repository root and commit it"
               % (name, " ".join(command)))
    fresh_words, fresh_numbers = _text_and_numbers(fresh)
    committed_words, committed_numbers = _text_and_numbers(committed)
    assert fresh_words == committed_words, message
    np.testing.assert_allclose(fresh_numbers, committed_numbers, rtol=DRIFT_RTOL, atol=DRIFT_ATOL,
                               err_msg=message)


def test_write_is_atomic_on_refusal(tmp_path):
    """A refused design leaves an existing file untouched and no temporary file behind."""
    params = load_params("lego")
    bad = design_schedule(params, [0.05, 5.0])
    path = tmp_path / "g.yaml"
    path.write_text("previous\n")
    with pytest.raises(UserError):
        write_gains(str(path), bad)
    assert path.read_text() == "previous\n"
    assert sorted(os.listdir(tmp_path)) == ["g.yaml"]


def test_the_committed_files_are_distinct_designs():
    """No two committed gains files hold the same design (a copy would ride as a second law and be none)."""
    schedules = []
    for name in ["default.yaml"] + [name for name, _, _ in COMMITTED]:
        with open(os.path.join(REPO, "gains", name)) as handle:
            schedules.append(yaml.safe_load(handle)["schedule"])
    for i in range(len(schedules)):
        for j in range(i):
            assert schedules[i][0]["K"] != schedules[j][0]["K"], (i, j)


def test_the_bricks_loader_accepts_what_the_tool_writes(tmp_path):
    """The real consumer: ev3bike.onboard.gains.load_gains reads a current-estimate design (the Riccati one the
    default's 9-ms sheet is), the committed default (the tuned lqr_current_by_latency file; that it is exactly what the
    tool writes is the tuning's drift test's) and a forced file unchanged."""
    from ev3bike.design.schedule import DesignSettings
    from ev3bike.onboard.gains import load_gains
    p = load_params("lego")
    schedule = design_schedule(p, settings=DesignSettings.from_params(p, current=True))
    written = str(tmp_path / "current.yaml")
    write_gains(written, schedule)
    g = load_gains(written)
    assert g.controller["kind"] == "lqr_current"
    assert [e.speed_mps for e in g.schedule] == schedule.speeds
    for entry, d in zip(g.schedule, schedule.designs):
        assert entry.K == d.K.ravel().tolist() and entry.M == d.M.tolist() and entry.K_u == d.K_u
    assert g.sample_time_s == 0.01 and g.provenance["forced"] is False
    default = load_gains(DEFAULT)
    with open(DEFAULT) as handle:
        committed = yaml.safe_load(handle)
    assert default.controller["kind"] == "lqr_current_by_latency" and default.provenance["forced"] is False
    assert default.warnings == []
    latencies = sorted(set(e.latency_s for e in default.schedule))
    assert len(latencies) >= 2          # one sheet per measured latency, each over the design's speeds
    assert [e.speed_mps for e in default.schedule] == schedule.speeds * len(latencies)
    assert [e.K for e in default.schedule] == [e["K"] for e in committed["schedule"]]
    bad = design_schedule(load_params("lego"), [0.05, 5.0])
    path = str(tmp_path / "forced.yaml")
    write_gains(path, bad, force=True)
    assert load_gains(path).provenance["forced"] is True


def test_regenerating_is_byte_identical_run_to_run(tmp_path, monkeypatch, capsys):
    """Another process writes the same file byte for byte but the date (session 6 saw the default's last digits
    move): with another number of BLAS threads and another hash seed (a set's or dict's order would show). What
    does move them is another BLAS kernel or library release: OPENBLAS_CORETYPE=Sandybridge instead of this
    machine's Haswell changes K's 12th digit (docs/gains.md); the drift test's DRIFT_RTOL is for that. Two
    speeds: the default's code paths (the design, the half-way check, the margins) at a fifth of its time."""
    import subprocess
    import sys
    command = ["design", "lego", "--speeds", "0.3,0.531", "--out", "g.yaml"]
    threads = "2" if os.environ.get("OPENBLAS_NUM_THREADS") == "1" else "1"
    env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads,
               PYTHONHASHSEED=str(12345 if os.environ.get("PYTHONHASHSEED") != "12345" else 54321))
    texts = []
    for where in ("this process", "another"):
        out = tmp_path / where.replace(" ", "-")
        out.mkdir()
        if where == "this process":
            monkeypatch.chdir(out)
            assert main(command) == 0
            capsys.readouterr()
        else:
            subprocess.run([sys.executable, "-c", "import sys; from ev3bike.cli import main; sys.exit(main(%r))"
                            % command], check=True, env=env, cwd=str(out), stdout=subprocess.DEVNULL)
        texts.append(re.sub(r'(?m)^  date: "[^"]*"', "", (out / "g.yaml").read_text()))
    assert texts[0] == texts[1]
    assert re.search(r"K: \[-\d", texts[0]) and "controller: {kind: lqr_current}" in texts[0]
