"""The ev3 backend across a program's life: signals from a dropped ssh session, resident rides, new_ride()."""
import csv
import io
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from prompts import OnPrompt
from hal_rig import Rig
from ev3bike.hal.ev3 import Ev3Hardware
from ev3bike.testing.sysfs_tree import build_tree
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.main import main

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAINS = os.path.join(REPO, "gains", "default.yaml")


def _gains_file(tmp_path, **machine):
    """The default gains with some ``machine`` keys changed (regex edits keep the file's text)."""
    with open(GAINS) as f:
        text = f.read()
    # Real-time rides on a loaded test machine: ten late ticks in a row are not what these tests are about.
    machine.setdefault("overrun_limit", 100000)
    for key, value in machine.items():
        text, n = re.subn(r"^  %s: [^#\n]*" % key, "  %s: %s " % (key, value), text, flags=re.M)
        assert n == 1, key
    path = str(tmp_path / "gains.yaml")
    with open(path, "w") as f:
        f.write(text)
    return path


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT])
def test_a_hangup_mid_ride_stops_every_motor(tmp_path, sig, spawn):
    """An ssh session dropped mid-ride sends SIGHUP: a real process, the real ev3dev2, a still fake tree.

    Without a handler the default action kills the process with the drive
    motor's duty_cycle_sp at 90 and run-direct: the bike drives away.
    """
    gains = _gains_file(tmp_path, calibrate_s=0.5)
    drive_pct = load_gains(gains).machine.drive_pct
    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)
    logs = tmp_path / "logs"
    child = spawn([sys.executable, "-m", "ev3bike", "--backend", "ev3", "--sysfs-root", tree.root, "--once",
                   "--gains", gains, "--log-dir", str(logs), "--time-limit", "none"], cwd=str(tmp_path))
    child.wait_until(lambda: tree["drive"].read("duty_cycle_sp") == str(drive_pct), what="the run phase (driving)")
    assert tree["drive"].read("command") == "run-direct"
    time.sleep(0.2)
    child.signal(sig)
    status, out, err = child.finish(timeout_s=30)
    assert status == 128 + sig, (out, err)
    assert "Traceback" not in err
    assert "stopped: %s" % sig.name in out
    for role in ("steer", "drive", "kickstand"):
        assert tree[role].read("duty_cycle_sp") == "0", role
        assert tree[role].read("command") == "stop", role
    (log,) = os.listdir(str(logs))
    with open(str(logs / log)) as f:
        assert "# end: reason=%s fault=1" % sig.name in f.read()


def test_a_hangup_between_resident_rides_ends_the_program(tmp_path, spawn):
    """SIGHUP while the resident program waits for Enter: it exits 129 with the motors stopped."""
    gains = _gains_file(tmp_path, calibrate_s=0.5, time_limit_s=0.2)
    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)
    child = spawn([sys.executable, "-m", "ev3bike", "--backend", "ev3", "--sysfs-root", tree.root,
                   "--gains", gains, "--log-dir", str(tmp_path / "logs")], stdin=subprocess.PIPE, cwd=str(tmp_path))
    lines = []
    while not any(l.startswith("Press Enter") for l in lines):
        lines.append(child.proc.stdout.readline())
        assert lines[-1], "".join(lines) + child.proc.stderr.read()
    child.signal(signal.SIGHUP)
    status, _out, err = child.finish(timeout_s=30)
    assert status == 128 + signal.SIGHUP, err
    assert "Traceback" not in err
    for role in ("steer", "drive", "kickstand"):
        assert tree[role].read("duty_cycle_sp") == "0", role
        assert tree[role].read("command") == "stop", role


def _stdin(text):
    """A real pipe holding ``text`` then end of input (the program select()s on stdin)."""
    r, w = os.pipe()
    os.write(w, text.encode())
    os.close(w)
    return os.fdopen(r, "r")


def test_resident_rides_keep_the_steer_encoder_zero(tmp_path, monkeypatch):
    """Two resident rides on a still tree: the hardware is opened (motors reset) once, not per ride.

    Between the rides the fork is moved 37 degrees (written into the tree's
    steer ``position``); the second ride reads 37, not a re-zeroed encoder. The
    fake tree does not act on ``reset`` (a reset followed at once by run-direct
    collapses to run-direct, ev3bike.testing.sysfs_kernel), so python-ev3dev2's own
    ``Motor.reset`` is watched as well (the real method still runs).
    """
    monkeypatch.setenv("FAKE_SYS", "1")
    import ev3dev2.motor

    resets = []
    real_reset = ev3dev2.motor.Motor.reset

    def watched_reset(motor, *args, **kwargs):
        resets.append(motor.address)
        return real_reset(motor, *args, **kwargs)

    monkeypatch.setattr(ev3dev2.motor.Motor, "reset", watched_reset)
    gains = _gains_file(tmp_path, calibrate_s=0.5, time_limit_s=0.2)
    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)

    def move_the_fork(asked):
        if asked == 1:
            with open(tree["steer"].attr("position"), "w") as f:
                f.write("37\n")

    out, err = OnPrompt(move_the_fork), io.StringIO()
    logs = tmp_path / "logs"
    status = main(["--backend", "ev3", "--sysfs-root", tree.root, "--gains", gains, "--log-dir", str(logs)],
                  stdin=_stdin("\n"), out=out, err=err)
    assert status == 0, (out.getvalue(), err.getvalue())
    assert out.getvalue().count("stopped: time_limit") == 2
    assert sorted(a.split(":")[-1] for a in resets) == ["outA", "outB", "outD"]    # once per motor: one open()
    names = sorted(os.listdir(str(logs)), key=lambda n: n[:-len(".csv")])
    first, second = (_rows(str(logs / n)) for n in names)
    assert {r["steer_deg"] for r in first} == {"0"}
    assert {r["steer_deg"] for r in second} == {"37"}
    assert tree["drive"].read("command") == "stop" and tree["drive"].read("duty_cycle_sp") == "0"


def test_new_ride_puts_the_motors_back_to_run_direct(tmp_path):
    """Two resident rides of one simulated bike behind a fake tree: the second one drives too.

    After a ride every motor gets ``stop``; the fake kernel (ev3bike.testing.sysfs_kernel)
    then ignores duties until ``run-direct``, so the second ride moves only if
    new_ride() restored it. (Nobody carries this bike back: it starts the second
    ride leaning on its stand, its fork flops to the stop during calibration and
    it falls after lift-off, so only the drive is checked here.)
    """
    gains = load_gains(GAINS)
    rig = Rig(tmp_path / "sys", gains.hardware, seed=2)
    travelled = []

    def factory(args, backend):
        return rig.hw

    def note(asked):
        travelled.append(rig.bike.truth().travelled_m)

    out, err = OnPrompt(note), io.StringIO()
    try:
        main(["--backend", "ev3", "--sysfs-root", rig.tree.root, "--gains", GAINS,
              "--log-dir", str(tmp_path / "logs"), "--time-limit", "3"],
             hardware_factory=factory, stdin=_stdin("\n"), out=out, err=err)
        travelled.append(rig.bike.truth().travelled_m)
        files = rig.world.motor_files()
    finally:
        rig.close()
    assert "Traceback" not in err.getvalue()
    assert out.getvalue().count("ride: ") == 2, out.getvalue()
    assert travelled[0] > 0.5 and travelled[-1] - travelled[0] > 0.2, travelled
    assert files == {"steer": (0, "stop"), "drive": (0, "stop"), "kickstand": (0, "stop")}
    names = sorted(os.listdir(str(tmp_path / "logs")), key=lambda n: n[:-len(".csv")])
    second = _rows(str(tmp_path / "logs" / names[1]))
    run = [int(r["drive_deg"]) for r in second if r["phase"] == "run"]
    assert run[-1] - run[0] > 200          # the drive encoder counted: the wheel turned


def test_new_ride_before_open_is_a_clear_error(tmp_path):
    from ev3bike.hal.interface import DeviceLost

    with pytest.raises(DeviceLost, match="not open"):
        Ev3Hardware(sysfs_root=str(tmp_path)).new_ride()
