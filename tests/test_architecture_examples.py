"""docs/architecture.md's "How to extend it": its examples run, and each does what the page says.

The page's Python blocks whose first line is ``# example: NAME`` are executed here; each test then
checks the claim the page makes about that change (the files it says are all that is needed).
"""
import os
import re

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGE = os.path.join(REPO, "docs", "architecture.md")


def _examples():
    with open(PAGE) as f:
        text = f.read()
    found = {}
    for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        first = block.split("\n", 1)[0]
        if first.startswith("# example:"):
            found[first.split(":", 1)[1].strip()] = block
    return found


def _run(name):
    block = _examples()[name]
    namespace = {"__name__": "architecture_example_" + name.replace(" ", "_")}
    exec(compile(block, "%s (example: %s)" % (PAGE, name), "exec"), namespace)
    return namespace


def test_the_page_has_the_examples_it_announces():
    assert {"effect", "log column", "control law"} <= set(_examples())


def test_a_new_effect_is_one_class_and_one_entry(monkeypatch, tmp_path):
    from ev3bike.onboard.main import main
    from ev3bike.physics import effectbase
    from ev3bike.physics.effects import EFFECTS, parse_effect

    GearDrag = _run("effect")["GearDrag"]
    monkeypatch.setitem(EFFECTS, GearDrag.name, GearDrag)        # "joins the tuple that builds EFFECTS"
    # the stage's contract, as tests/physics/test_effect_stages.py checks every library entry
    assert [s for s in effectbase.STAGES if issubclass(GearDrag, s)] == [effectbase.TorqueEffect]
    drag = parse_effect("gear_drag:c_nms2=0.001")
    assert drag.friction_nm(2.0) == pytest.approx(0.004) and drag.friction_nm(-2.0) == pytest.approx(-0.004)
    # the simulated bike rides with it through the real runtime, nothing else changed
    logs = tmp_path / "logs"
    status = main(["--once", "--backend", "fake", "--obstacle-m", "none", "--time-limit", "4",
                   "--effect", "gear_drag:c_nms2=0.001", "--log-dir", str(logs)], stdin=open(os.devnull))
    assert status == 0
    (log,) = os.listdir(str(logs))
    # and the lab takes it as a candidate: diagnose tries every entry of EFFECTS
    import importlib
    diagnose_module = importlib.import_module("ev3bike.lab.diagnose")
    assert diagnose_module.EFFECTS is EFFECTS and "gear_drag" in diagnose_module.EFFECTS


def test_a_new_log_column_is_read_by_the_readers_that_do_not_know_it(tmp_path):
    """The page's claim behind "3 files": every reader looks columns up by name, so a log with a
    column they have never heard of (as the next version writes it) still reads, column for column."""
    from ev3bike.logs import read_log
    from ev3bike.onboard.log import COLUMNS
    from ev3bike.view.ridelog import read_ride

    _run("log column")
    rows = []
    for k in range(400):
        values = dict.fromkeys(COLUMNS, 0)
        values.update(tick=k, t_us=10000 * k, phase="calibrate" if k < 100 else "run", gyro_dps=k % 3,
                      steer_deg=k % 5, battery_mv=8000, dist_mm=2550, kick_up=int(k > 150))
        rows.append(",".join(str(values[c]) for c in COLUMNS) + ",%d" % (37000 + k))
    header = ["# ev3bike-log/1", "# version: ev3bike test", "# gains: gains/default.yaml",
              "# sample_time_s: 0.01", "# calibration: gyro_offset_dps=1.0 kick_zero_deg=0 samples=100"]
    path = tmp_path / "ride-new-column.csv"
    path.write_text("\n".join(header + [",".join(COLUMNS) + ",cpu_temp_mc"] + rows) + "\n")
    log = read_log(str(path))
    assert list(log.columns["steer_deg"][:6]) == [0, 1, 2, 3, 4, 0]
    assert len(log.columns["tick"]) == 400
    ride = read_ride(str(path))
    assert len(ride.columns["t_us"]) == 400


def test_a_new_log_column_is_the_three_edits_the_page_names(tmp_path):
    """The page's "3 files", made on a copy of the package: one entry at the end of COLUMN_TABLE, its
    value at the end of Ride._tick's row tuple, the docs table regenerated. A simulated ride of the copy
    then logs the column, with the header, the row format and the readers following by themselves."""
    import shutil
    import subprocess
    import sys

    from ev3bike.logs import read_log

    copy = tmp_path / "copy"
    shutil.copytree(os.path.join(REPO, "ev3bike"), str(copy / "ev3bike"),
                    ignore=shutil.ignore_patterns("__pycache__"))

    def edit(relative, old, new):
        path = copy / "ev3bike" / relative
        text = path.read_text()
        assert text.count(old) == 1, (relative, old)       # the place the page names is there, once
        path.write_text(text.replace(old, new))
    # 1. ev3bike/onboard/log.py: the entry, at the end of COLUMN_TABLE
    edit("onboard/log.py", "\n)\n\n#: The names alone",
         '\n    ("battery_cv", "cV", "battery voltage in centivolts (a new column)"),\n)\n\n#: The names alone')
    # 2. ev3bike/onboard/statemachine.py: its value at the end of the row tuple in Ride._tick
    edit("onboard/statemachine.py", "duration_us, late_us, keeper.overruns, latency_us))",
         "duration_us, late_us, keeper.overruns, latency_us, self.battery_mv // 10))")
    # 3. docs/log.md's table, regenerated from the copy's table
    env = dict(os.environ, PYTHONPATH=str(copy), OPENBLAS_NUM_THREADS="1")
    table_md = subprocess.run([sys.executable, "-c", "from ev3bike.onboard.log import markdown_table; "
                               "import ev3bike; print(ev3bike.__file__); print(markdown_table())"],
                              env=env, cwd=str(tmp_path), capture_output=True, text=True, check=True).stdout
    assert table_md.startswith(str(copy)), table_md               # the copy's package, not the repository's
    assert table_md.rstrip().endswith("| `battery_cv` | cV | battery voltage in centivolts (a new column) |")
    logs = tmp_path / "logs"
    done = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--obstacle-m", "none",
                           "--time-limit", "1", "--log-dir", str(logs),
                           "--gains", os.path.join(REPO, "gains", "default.yaml")], env=env, cwd=str(tmp_path),
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    (name,) = os.listdir(str(logs))
    log = read_log(str(logs / name))            # the repository's reader: by name, the new column too
    cv, mv = log.columns["battery_cv"], log.columns["battery_mv"]
    assert len(cv) == len(mv) > 300 and (cv == mv // 10).all() and cv.max() > 500


#: the columns a ride's law decides (the timing columns are the machine's)
LAW_COLUMNS = ("tick", "phase", "steer_deg", "steer_pct", "u_ppm", "theta_urad", "delta_urad",
               "theta_dot_uradps", "delta_dot_uradps", "kick_up")


def test_a_new_control_law_is_one_file_and_its_entry(monkeypatch, tmp_path):
    """The page's toy law, registered as its one entry in LAWS, rides the simulated bike through the
    real loader and runtime: with a trim of 0 exactly the thesis's ride, with a trim its first
    balancing command moved by the trim and nothing before it."""
    import copy
    import types

    import pandas as pd
    import yaml

    from ev3bike.errors import ConfigError
    from ev3bike.onboard import laws
    from ev3bike.onboard.gains import load_gains
    from ev3bike.onboard.main import main

    lqr_trim = types.ModuleType("ev3bike.onboard.laws.lqr_trim")      # "ev3bike/onboard/laws/lqr_trim.py"
    lqr_trim.__dict__.update((k, v) for k, v in _run("control law").items() if not k.startswith("__"))
    monkeypatch.setitem(laws.LAWS, "lqr_trim", lqr_trim)             # "joins LAWS"
    with open(os.path.join(REPO, "gains", "thesis.yaml")) as f:
        thesis = yaml.safe_load(f)

    def gains(kind, trim=None):
        doc = copy.deepcopy(thesis)
        doc["controller"] = {"kind": kind}
        for entry in doc["schedule"]:
            if trim is not None:
                entry["u_trim"] = trim
        path = tmp_path / ("%s-%s.yaml" % (kind, trim))
        path.write_text(yaml.safe_dump(doc))
        return str(path)

    def ride(path):
        logs = tmp_path / ("logs-" + os.path.basename(path))
        status = main(["--once", "--backend", "fake", "--seed", "1", "--obstacle-m", "none", "--time-limit", "4",
                       "--gains", path, "--log-dir", str(logs)], stdin=open(os.devnull))
        assert status == 0
        (name,) = os.listdir(str(logs))
        return pd.read_csv(str(logs / name), comment="#")

    # the loader reads the law's key, and refuses the file without it, naming it
    assert load_gains(gains("lqr_trim", 0.02)).schedule[3].u_trim == 0.02
    with pytest.raises(ConfigError, match=r"schedule\[0\]\.u_trim"):
        load_gains(gains("lqr_trim"))
    plain, zero, trimmed = ride(gains("lqr")), ride(gains("lqr_trim", 0.0)), ride(gains("lqr_trim", 0.02))
    balancing = plain.index[(plain.phase == "run") & (plain.u_ppm != 0)]     # the ticks the law ran
    assert len(balancing) > 50
    for column in LAW_COLUMNS:
        assert (plain[column] == zero[column]).all(), column
    first = balancing[0]                      # before it, the fork centring on the kickstand
    cols = list(LAW_COLUMNS)
    assert (plain[cols][:first] == trimmed[cols][:first]).all().all()
    assert abs(trimmed.u_ppm[first] - plain.u_ppm[first] - 20000) <= 1      # u = -K x + u_trim, same x
    assert (trimmed.steer_pct[balancing] != plain.steer_pct[balancing]).any()
