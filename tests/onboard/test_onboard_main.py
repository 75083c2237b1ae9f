"""``python3 -m ev3bike``: bad gains refused before any motor moves, real processes, signals, resident mode, imports."""
import io
import os
import re
import signal
import stat
import subprocess
import sys
import time

import pandas as pd
import pytest

from onboard_helpers import DEFAULT_GAINS, REPO, EditingKeyboard, write_gains
from onboard_scripted import ScriptedHardware
from ev3bike.onboard.main import main

TESTS = os.path.dirname(os.path.abspath(__file__))


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([REPO, TESTS] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def _run_main(argv, hw=None):
    made = []

    def factory(args, backend):
        made.append(hw or ScriptedHardware())
        return made[-1]
    out, err = io.StringIO(), io.StringIO()
    status = main(argv, hardware_factory=factory, out=out, err=err, stdin=io.StringIO(""))
    return status, out.getvalue(), err.getvalue(), made


# -- bad input: refused before any motor moves ---------------------------------------
@pytest.mark.parametrize("change,key", [
    (lambda d: d["schedule"][0].update(L=[[1, 2]] * 3), "schedule[0].L"),
    (lambda d: d["machine"].update(kick_down_pct=250), "machine.kick_down_pct"),
    (lambda d: d["hardware"]["steer"].update(port="outE"), "hardware.steer.port"),
    (lambda d: d.update(comment="hello"), "comment"),
])
def test_bad_gains_are_refused_before_any_hardware(tmp_path, gains_doc, change, key):
    change(gains_doc)
    path = write_gains(tmp_path / "bad.yaml", gains_doc)
    status, out, err, made = _run_main(["--once", "--gains", path, "--log-dir", str(tmp_path / "logs")])
    assert status == 2
    (line,) = err.splitlines()     # the refusal alone: no "riding the simulated bike" before it
    assert line.startswith("ev3bike: error: %s: %s: " % (path, key))
    assert made == [] and not os.path.exists(str(tmp_path / "logs"))     # no backend made, no log


def test_malformed_yaml_is_refused_in_a_real_process(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("format: [unclosed\n")
    proc = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--gains", str(path),
                           "--log-dir", str(tmp_path / "logs")], capture_output=True, text=True, env=_env(),
                          cwd=str(tmp_path), timeout=60)
    assert proc.returncode == 2
    assert "(yaml): not valid YAML: line" in proc.stderr and "Traceback" not in proc.stderr
    assert not os.path.exists(str(tmp_path / "logs"))


def _hand_broken_default(tmp_path):
    """gains/default.yaml with its first gain typed as a word, as a user's edit might leave it."""
    with open(DEFAULT_GAINS) as f:
        text = f.read()
    first = re.search(r"\n    K: \[(-?[0-9.e-]+),", text)
    path = tmp_path / "default.yaml"
    path.write_text(text[:first.start(1)] + "abc" + text[first.end(1):])
    return str(path)


def _files(root):
    """Every regular file's bytes under ``root`` (a motor's attributes are; a fake sensor's values are sockets)."""
    found = {}
    for folder, _dirs, names in os.walk(root):
        for name in names:
            path = os.path.join(folder, name)
            if stat.S_ISREG(os.lstat(path).st_mode):
                with open(path, "rb") as f:
                    found[os.path.relpath(path, root)] = f.read()
    return found


@pytest.mark.parametrize("backend", ["auto", "ev3"])
@pytest.mark.parametrize("command", [[], ["motor-step", "--duty", "40"]], ids=["ride", "motor-step"])
def test_a_bad_gains_file_is_the_only_line_before_the_backend_s_notice(tmp_path, backend, command):
    # auto on a tree without motors falls back to the simulated bike; its "riding the simulated bike
    # (fake backend)" came before the refusal, saying the opposite of what happened. On the brick's
    # path (ev3, a fake sysfs tree) nothing of the tree is written: no motor moves.
    from ev3bike.onboard.gains import load_gains
    from ev3bike.testing.sysfs_tree import build_tree
    root = str(tmp_path / "sys")
    if backend == "ev3":
        build_tree(root, load_gains(DEFAULT_GAINS).hardware)
    else:
        os.makedirs(os.path.join(root, "class", "tacho-motor"))
    before = _files(root)
    assert backend == "auto" or "class/tacho-motor/motor0/command" in before
    path = _hand_broken_default(tmp_path)
    argv = command or ["--once"]
    proc = subprocess.run([sys.executable, "-m", "ev3bike"] + argv + [
        "--backend", backend, "--sysfs-root", root, "--gains", path, "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        "ev3bike: error: %s: schedule[0].K[0]: expected a number, got 'abc'" % path], proc.stderr
    assert not os.path.exists(str(tmp_path / "logs"))
    assert _files(root) == before


def test_a_bad_reload_in_resident_mode_waits_for_a_fix(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    good = open(path).read()
    # each Enter also edits the gains file: break it, then fix it
    keyboard = EditingKeyboard(path, [good.replace("kick_down_pct: 20", "kick_down_pct: 200"), good])
    hw = ScriptedHardware()
    out, err = io.StringIO(), io.StringIO()
    status = main(["--gains", path, "--log-dir", str(tmp_path / "logs")],
                  hardware_factory=lambda a, b: hw, out=out, err=err, stdin=keyboard)
    assert status == 0
    assert out.getvalue().count("stopped: obstacle") == 2
    assert out.getvalue().count("Press Enter") == 3
    assert "machine.kick_down_pct: 200 is out of range" in err.getvalue()
    assert "fix it and press Enter again" in err.getvalue()
    assert len(os.listdir(str(tmp_path / "logs"))) == 2


def test_time_limit_option(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    status, out, err, made = _run_main(["--once", "--gains", path, "--log-dir", str(tmp_path),
                                        "--time-limit", "0.7"], hw=ScriptedHardware(obstacle_m=None))
    assert status == 0 and "stopped: time_limit" in out
    status, out, err, made = _run_main(["--once", "--gains", path, "--time-limit", "-3"])
    assert status == 2


def test_summary_and_fault_status(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    hw = ScriptedHardware(fail={"steer_deg": 1.5})
    status, out, err, made = _run_main(["--once", "--gains", path, "--log-dir", str(tmp_path)], hw=hw)
    assert status == 1
    assert "stopped: device_lost (steer_deg lost at t=1.500)" in out
    assert re.search(r"^log: .*ride-\d{8}-\d{6}\.csv$", out, re.M)
    assert hw.calls[-1] == "close" and hw.last_duty("steer") == 0


def test_motor_step_dispatches_to_the_motor_step_experiment(tmp_path):
    status = main(["motor-step", "--duty", "40,-40", "--backend", "fake", "--step-s", "0.2", "--rest-s", "0.1",
                   "--log-dir", str(tmp_path)], out=io.StringIO(), err=io.StringIO())
    assert status == 0
    (name,) = os.listdir(str(tmp_path))
    assert name.startswith("motorstep-")
    with open(os.path.join(str(tmp_path), name)) as f:
        rows = [l for l in f if l[:1].isdigit()]
    assert len(rows) >= 2 * 100 and {r.split(",")[1] for r in rows} == {"40", "-40"}


def test_version_needs_no_backend(tmp_path):
    out = io.StringIO()
    assert main(["--version", "--backend", "ev3", "--sysfs-root", str(tmp_path)], out=out) == 0
    assert out.getvalue() == "ev3bike 0.1.0\n"


# -- the simulated bike, end to end, in a real process -----------------------------------
def test_python_m_ev3bike_once_rides_the_simulated_bike_to_an_obstacle(tmp_path):
    logs = tmp_path / "logs"
    proc = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--log-dir", str(logs)],
                          capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "riding the simulated bike (fake backend)" in proc.stderr
    assert "stopped: obstacle" in proc.stdout
    lean = float(re.search(r"peak \|lean\| ([\d.]+) deg", proc.stdout).group(1))
    assert lean < 10
    (name,) = os.listdir(str(logs))
    assert "log: %s" % os.path.join(str(logs), name) in proc.stdout
    df = pd.read_csv(os.path.join(str(logs), name), comment="#")
    assert list(dict.fromkeys(df.phase)) == ["calibrate", "run", "stop"]
    assert df.kick_up.max() == 1 and df.kick_up.iloc[-1] == 0
    with open(os.path.join(str(logs), name)) as f:
        text = f.read()
    assert "# backend: fake" in text and "# gains: %s" % DEFAULT_GAINS in text
    assert "\n# end: reason=obstacle fault=0" in text


def test_resident_mode_reloads_the_gains_between_rides(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "ev3bike", "--backend", "fake", "--gains", path,
                             "--log-dir", str(logs), "--time-limit", "2", "--obstacle-m", "none"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(), cwd=str(tmp_path))
    try:
        lines = []
        while not any(l.startswith("Press Enter") for l in lines):
            lines.append(proc.stdout.readline())
            assert lines[-1], "".join(lines) + proc.stderr.read()
        gains_doc["machine"]["drive_pct"] = 80
        write_gains(path, gains_doc)
        proc.stdin.write("\n")
        proc.stdin.flush()
        rest, err = proc.communicate(timeout=120)     # closes stdin: end of input ends the program
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    out = "".join(lines) + rest
    assert out.count("stopped: time_limit") == 2
    names = sorted(os.listdir(str(logs)), key=lambda n: n[:-len(".csv")])   # ride-X before ride-X-2
    assert len(names) == 2
    first, second = (pd.read_csv(os.path.join(str(logs), n), comment="#") for n in names)
    assert first.drive_pct.max() == 90 and second.drive_pct.max() == 80


def test_resident_mode_quits_on_q(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    logs = tmp_path / "logs"
    done = subprocess.run([sys.executable, "-m", "ev3bike", "--backend", "fake", "--gains", path,
                           "--log-dir", str(logs), "--time-limit", "1", "--obstacle-m", "none"],
                          input="q\n\n\n", capture_output=True, text=True, env=_env(), cwd=str(tmp_path),
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("stopped: time_limit") == 1     # the Enters after q are never read
    assert len(os.listdir(str(logs))) == 1


# -- signals: a real process on a real-time scripted bike ----------------------------------
SIGNAL_CHILD = r"""
import sys
from onboard_scripted import ScriptedHardware
from ev3bike.onboard.main import main
hw = ScriptedHardware(obstacle_m=None, realtime=True, journal={journal!r})
sys.exit(main(["--once", "--gains", {gains!r}, "--log-dir", {logs!r}, "--time-limit", "none"],
              hardware_factory=lambda args, backend: hw))
"""


@pytest.mark.parametrize("sig,status,reason", [(signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM")])
def test_a_signal_stops_the_motors_and_lowers_the_kickstand(tmp_path, gains_doc, sig, status, reason, spawn):
    gains_doc["machine"]["calibrate_s"] = 0.5
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    journal = str(tmp_path / "journal.txt")
    logs = str(tmp_path / "logs")
    code = SIGNAL_CHILD.format(journal=journal, gains=gains, logs=logs)
    child = spawn([sys.executable, "-c", code], env=_env(), cwd=str(tmp_path))
    child.wait_until(lambda: os.path.exists(journal) and "kick 0\n" in open(journal).read(), timeout_s=30,
                     what="riding with the kickstand up")
    time.sleep(0.3)
    child.signal(sig)
    status_seen, out, err = child.finish(timeout_s=30)
    assert status_seen == status, err
    assert "stopped: %s" % reason in out
    lines = [l.split() for l in open(journal).read().splitlines()]
    assert lines[-1][1] == "stop_all"
    last = {}
    for t, motor, pct in lines[:-1]:
        last[motor] = int(pct)
    assert last["steer"] == 0 and last["drive"] == 0 and last["kick"] == -20   # kickstand pressed down
    (name,) = os.listdir(logs)
    with open(os.path.join(logs, name)) as f:
        assert "# end: reason=%s fault=1" % reason in f.read()


# -- what the brick imports ----------------------------------------------------------------
FORBIDDEN = ("numpy", "scipy", "filterpy", "matplotlib", "pandas", "ev3bike.physics", "ev3bike.design",
             "ev3bike.sim", "ev3bike.lab", "ev3bike.view", "ev3bike.sim.backend", "ev3bike.testing.sysfs_kernel",
             "ev3bike.cli")


def _imported(stderr):
    names = set()
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+\d+\s+\|\s+\d+\s+\|\s+(\S+)", line)
        if m:
            names.add(m.group(1))
    return names


def test_the_ev3_start_up_imports_only_the_brick_modules(tmp_path, gains_doc):
    """A whole ride on the ev3 backend over a still fake sysfs tree, imports listed by ``-X importtime``."""
    from ev3bike.testing.sysfs_kernel import build_tree
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.3)
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    root = str(tmp_path / "sys")
    build_tree(root, gains_doc["hardware"])
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "ev3bike", "--once", "--gains", gains,
                           "--sysfs-root", root, "--log-dir", str(tmp_path / "logs")],
                          capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120)
    assert "stopped:" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    names = _imported(proc.stderr)
    assert "ev3bike.hal.ev3" in names and "ev3dev2" in names and "yaml" in names
    assert "ev3bike.onboard.statemachine" in names
    bad = sorted(n for n in names if any(n == f or n.startswith(f + ".") for f in FORBIDDEN))
    assert bad == []
    # what the start-up leaves out since 2026-12-20 (benchmarks/startup.py: 150 -> 144 modules): OpenSSL's
    # hashlib for two SHA-256 digests, and ev3dev2's button module (with evdev) for the ultrasonic sensor's class
    assert sorted(names & {"hashlib", "_hashlib", "_blake2", "ev3dev2.sensor.lego", "ev3dev2.button", "evdev"}) == []
    ours = sorted(n for n in names if n.startswith("ev3bike"))
    brick = {"ev3bike", "ev3bike.errors", "ev3bike.__main__", "ev3bike.hal", "ev3bike.hal.interface",
             "ev3bike.hal.ev3", "ev3bike.onboard"}
    assert all(n in brick or n.startswith("ev3bike.onboard.") for n in ours), ours


def test_the_brick_s_launcher_without_a_venv_leaves_out_what_a_ride_never_uses(tmp_path, gains_doc):
    """As Brickman starts it: deploy's launcher (no ``-m``: no runpy) and ``python -S`` (no venv, whose
    editable-install finder would load importlib.util first), the packages' directories on PYTHONPATH."""
    import importlib.util
    import ev3dev2
    import yaml
    from ev3bike.testing.sysfs_tree import build_tree
    spec = importlib.util.spec_from_file_location("deploy", os.path.join(REPO, "deploy", "deploy.py"))
    deploy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(deploy)
    bundle = tmp_path / "bundle"
    bundle.mkdir()
    os.symlink(os.path.join(REPO, "ev3bike"), str(bundle / "ev3bike"))
    (bundle / deploy.LAUNCHER).write_text(deploy.LAUNCHER_TEXT)
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.3)
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    root = str(tmp_path / "sys")
    build_tree(root, gains_doc["hardware"])
    env = dict(os.environ)
    env.pop("FAKE_SYS", None)
    env["PYTHONPATH"] = os.pathsep.join(sorted(set(os.path.dirname(os.path.dirname(m.__file__)) for m in (ev3dev2, yaml))))
    # listening for a watcher, as the brick does by default on its /sys (a tree's ride must be asked to)
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.run([sys.executable, "-S", "-v", str(bundle / deploy.LAUNCHER), "--once", "--gains", gains,
                           "--sysfs-root", root, "--log-dir", str(tmp_path / "logs"), "--telemetry-port", str(port)],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path), timeout=120)
    assert "stopped:" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    names = set(re.findall(r"^import '([^']+)'", proc.stderr, re.M))
    assert "ev3bike.onboard.statemachine" in names and "ev3dev2.motor" in names and "site" not in names
    assert "_socket" in names and "ev3bike.onboard.telemetry" in names
    # importlib.util only for the simulator's backend; hashlib's OpenSSL for two digests; ev3dev2's buttons;
    # socket.py's wrapper (with selectors and array) for a UDP socket the C type serves alone
    assert sorted(names & {"importlib.util", "hashlib", "_hashlib", "ev3dev2.sensor.lego", "ev3dev2.button",
                           "socket", "selectors", "array"}) == []


def test_an_unwritable_log_directory_is_a_clear_error(tmp_path, gains_doc):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    status, out, err, made = _run_main(["--once", "--gains", path, "--log-dir", str(blocker / "logs")])
    assert status == 2 and "ev3bike: error: log directory" in err
    assert made[0].writes == []           # no motor was told anything


# -- where the gains and the logs are found --------------------------------------------------
def test_default_gains_come_from_the_current_directory_first(tmp_path, gains_doc):
    """No --gains: ./gains/default.yaml wins over the checkout's; logs go to ./logs."""
    gains_doc["machine"]["time_limit_s"] = 0.5
    gains_doc["machine"]["calibrate_s"] = 0.5
    (tmp_path / "gains").mkdir()
    path = write_gains(tmp_path / "gains" / "default.yaml", gains_doc)
    proc = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake"],
                          capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    (name,) = os.listdir(str(tmp_path / "logs"))
    with open(str(tmp_path / "logs" / name)) as f:
        text = f.read()
    assert "# gains: %s" % path in text
    assert "stopped: time_limit" in proc.stdout      # the default file would ride 10 s or to the obstacle


def test_no_gains_anywhere_is_a_one_line_error_naming_both_places_and_the_option(tmp_path, monkeypatch):
    from ev3bike.onboard import main as main_module
    monkeypatch.setattr(main_module, "DEFAULT_GAINS", str(tmp_path / "installed" / "gains" / "default.yaml"))
    monkeypatch.chdir(tmp_path)
    status, out, err, made = _run_main(["--once", "--backend", "fake"])
    assert status == 2 and made == []
    assert err.count("\n") == 1 and err.startswith("ev3bike: error: no gains file")
    assert os.path.join(str(tmp_path), "gains", "default.yaml") in err
    assert str(tmp_path / "installed" / "gains" / "default.yaml") in err and "--gains" in err


def test_help_names_the_default_places():
    from ev3bike.onboard.main import build_parser
    text = " ".join(build_parser().format_help().split())
    assert "logs/ in the current directory" in text
    assert "gains/default.yaml in the current directory" in text


# -- the summary on a simulated clock --------------------------------------------------------------
def test_the_simulated_clock_prints_no_tick_timing(tmp_path, gains_doc):
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.3)
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    proc = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--gains", path,
                           "--log-dir", str(tmp_path / "logs")],
                          capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "tick timing n/a (simulated clock)" in proc.stdout
    assert "mean tick" not in proc.stdout


def test_a_real_clock_prints_tick_timing(tmp_path, gains_doc):
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    status, out, err, made = _run_main(["--once", "--gains", path, "--log-dir", str(tmp_path)])
    assert re.search(r"max late [\d.]+ ms, mean tick [\d.]+ ms", out), out


def test_a_negative_seed_is_a_one_line_error_naming_the_option(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--seed", "-1", "--log-dir",
                           str(tmp_path / "logs")],
                          capture_output=True, text=True, env=_env(), cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "error: argument --seed: must be >= 0" in proc.stderr
    assert not (tmp_path / "logs").exists()


def test_resident_mode_opens_the_hardware_once(tmp_path, gains_doc):
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.3)
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    hw = ScriptedHardware(obstacle_m=None)
    r, w = os.pipe()
    os.write(w, b"\n\n")
    os.close(w)
    with os.fdopen(r, "r") as stdin:
        status = main(["--gains", path, "--log-dir", str(tmp_path)], hardware_factory=lambda a, b: hw,
                      out=io.StringIO(), err=io.StringIO(), stdin=stdin)
    assert status == 0
    assert [c for c in hw.calls if c in ("open", "new_ride", "close")] == ["open", "new_ride", "new_ride", "close"]


def test_a_closed_stdin_ends_the_program_after_the_ride_without_a_traceback(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    command = " ".join([sys.executable, "-m", "ev3bike", "--backend", "fake", "--gains", str(path),
                        "--log-dir", str(tmp_path / "logs"), "--time-limit", "1", "--obstacle-m", "none"])
    done = subprocess.run(["sh", "-c", command + " 0<&-"], capture_output=True, text=True, env=_env(),
                          cwd=str(tmp_path), timeout=120)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    assert done.stdout.count("stopped: time_limit") == 1


def test_the_summary_says_how_long_and_how_fast_it_balanced_and_which_gains(tmp_path):
    # python3 -m ev3bike --once on the simulated bike: the summary's balancing time and mean speed
    # are those of the logged ticks with the kickstand up; the gains file is named
    import glob
    import io
    import re
    import numpy as np
    from ev3bike.logs import read_log
    from ev3bike.onboard.main import main
    out = io.StringIO()
    assert main(["--once", "--backend", "fake", "--seed", "2", "--log-dir", str(tmp_path)], stdin=io.StringIO(),
                out=out, err=io.StringIO()) == 0
    text = out.getvalue()
    m = re.search(r"balancing ([\d.]+) s \(kickstand up\), mean speed ([\d.]+) m/s", text)
    assert m, text
    log = read_log(glob.glob(str(tmp_path / "ride-*.csv"))[0])
    up = (log["kick_up"] == 1) & (log.phase != "calibrate")     # calibrating, the stand is being pressed down
    assert float(m.group(1)) == pytest.approx(up.sum() * 0.01, abs=0.02)
    assert float(m.group(2)) == pytest.approx(np.mean(log["speed_mmps"][up]) / 1000.0, rel=0.05)
    ride = float(re.search(r"ride: ([\d.]+) s", text).group(1))
    assert float(m.group(1)) < ride - 3.0           # calibration (3 s) and the stop are not balancing
    assert re.search(r"^gains: .*gains/default\.yaml$", text, re.M)
