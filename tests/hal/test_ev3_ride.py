"""Whole rides of the real runtime on the ev3 backend: real python-ev3dev2, a fake sysfs tree, the simulated bike."""
import copy
import csv
import os
import re

import pytest

from hal_rig import Rig
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.statemachine import Ride

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAINS = os.path.join(REPO, "gains", "default.yaml")


@pytest.fixture(scope="module")
def gains():
    return load_gains(GAINS)


def read_log(path):
    with open(path) as f:
        text = f.read()
    rows = list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))
    comments = [line for line in text.splitlines() if line.startswith("#")]
    return rows, comments


def with_hardware(gains, hardware):
    g = copy.copy(gains)
    g.hardware = hardware
    return g


def test_calibrate_run_stop_through_ev3dev2_and_sysfs(tmp_path, gains):
    rig = Rig(tmp_path / "sys", gains.hardware, seed=1)
    try:
        rig.hw.open(gains.hardware)
        result = Ride(rig.hw, gains, str(tmp_path / "logs")).run()
        assert not result.fault, result
        assert result.reason in ("obstacle", "time_limit")
        assert result.calibration["ok"]
        assert not rig.bike.truth().fallen
        rows, comments = read_log(result.log_path)
        phases = [r["phase"] for r in rows]
        assert phases[0] == "calibrate" and "run" in phases and phases[-1] == "stop"
        assert any(c.startswith("# backend: ev3") for c in comments)
        assert any(c.startswith("# end: reason=%s" % result.reason) for c in comments)
        # The bike rode: the drive encoder moved and the kickstand went up and down again.
        assert int(rows[-1]["drive_deg"]) > 1000
        assert any(r["kick_up"] == "1" for r in rows) and rows[-1]["kick_up"] == "0"
        # Every motor off at the end, as the fake kernel sees it.
        assert rig.world.motor_files() == {"steer": (0, "stop"), "drive": (0, "stop"), "kickstand": (0, "stop")}
    finally:
        rig.close()


def test_reversed_mounting_rides_the_same(tmp_path, gains):
    """All signs -1 and other ports: the runtime sees the same bike, the log has the same rows."""
    reversed_hw = {
        "steer": dict(gains.hardware["steer"], port="outC", sign=-1),
        "drive": dict(gains.hardware["drive"], port="outA", sign=-1),
        "kickstand": dict(gains.hardware["kickstand"], port="outB", sign=-1),
        "gyros": [{"port": "in1", "sign": -1}],
        "ultrasonic": {"port": "in3"},
    }
    logs = []
    for name, hw_cfg in (("plain", gains.hardware), ("reversed", reversed_hw)):
        g = with_hardware(gains, hw_cfg)
        rig = Rig(tmp_path / name, hw_cfg, seed=1)
        try:
            rig.hw.open(hw_cfg)
            result = Ride(rig.hw, g, str(tmp_path / name / "logs"), time_limit_s=3.0).run()
        finally:
            rig.close()
        assert not result.fault, result
        logs.append(read_log(result.log_path)[0])
    assert logs[0] == logs[1]


@pytest.mark.parametrize("gyros", [1, 2])
def test_same_ride_as_the_fake_backend(tmp_path, gains, gyros):
    """The sysfs path adds nothing and loses nothing: same seed, same log rows as FakeHardware.

    With two gyros (thesis 3.3) both backends give the runtime the mean of the two.
    """
    from ev3bike.sim.backend import FakeHardware

    hw_cfg = dict(gains.hardware)
    if gyros == 2:
        hw_cfg["gyros"] = [{"port": "in2", "sign": 1}, {"port": "in3", "sign": -1}]
    g = with_hardware(gains, hw_cfg)
    rig = Rig(tmp_path / "sys", hw_cfg, seed=0)
    try:
        rig.hw.open(hw_cfg)
        via_sysfs = Ride(rig.hw, g, str(tmp_path / "a"), time_limit_s=3.0).run()
    finally:
        rig.close()
    from ev3bike.sim import WorldConfig
    # The fake kernel applies the duties written in a tick from that tick's start; the fake
    # backend's default applies the steer duty at the brick's latency: compare like with like.
    fake = FakeHardware(seed=0, config=WorldConfig(steer_latency_s=0.0))
    fake.open(hw_cfg)
    direct = Ride(fake, g, str(tmp_path / "b"), time_limit_s=3.0).run()
    assert not via_sysfs.fault, via_sysfs
    assert via_sysfs.reason == direct.reason
    assert read_log(via_sysfs.log_path)[0] == read_log(direct.log_path)[0]


@pytest.mark.parametrize("port, what", [
    ("outD", "kickstand motor"),
    ("in2", "gyro"),
    ("outB", "drive motor"),
])
def test_device_unplugged_mid_run_stops_the_ride(tmp_path, gains, port, what):
    rig = Rig(tmp_path / "sys", gains.hardware, seed=1)
    try:
        rig.hw.open(gains.hardware)
        rig.world.unplug_at(5.0, port)
        result = Ride(rig.hw, gains, str(tmp_path / "logs")).run()    # no exception escapes
        assert result.fault and result.reason == "device_lost"
        assert ("%s on port %s lost" % (what, port)) in result.detail
        # Found at the next access: gyro and drive are read every tick / every 10th,
        # the kickstand only while it moves (it is next lowered at the obstacle).
        assert 5.0 <= result.duration_s < (9.5 if port == "outD" else 5.2)
        # The motors that remain got duty 0 and stop.
        files = rig.world.motor_files()
        expected = {"steer", "drive", "kickstand"} - ({"kickstand"} if port == "outD" else
                                                      {"drive"} if port == "outB" else set())
        assert set(files) == expected
        assert all(files[role] == (0, "stop") for role in expected)
        # A readable log up to the loss, with the reason at its end.
        rows, comments = read_log(result.log_path)
        assert rows and all(len(r) == len(rows[0]) for r in rows)
        assert float(rows[-1]["t_us"]) / 1e6 < result.duration_s
        assert comments[-1].startswith("# end: reason=device_lost")
        assert port in comments[-1]
    finally:
        rig.close()


def test_main_rides_once_on_the_ev3_backend(tmp_path, gains):
    """``python3 -m ev3bike --backend ev3 --sysfs-root DIR --once``, in-process with the world as clock."""
    import io

    from ev3bike.hal.ev3 import Ev3Hardware
    from ev3bike.onboard.main import main

    rig = Rig(tmp_path / "sys", gains.hardware, seed=1)
    made = []

    def factory(args, backend):
        assert backend == "ev3" and args.sysfs_root == str(tmp_path / "sys")
        made.append(Ev3Hardware(sysfs_root=args.sysfs_root, clock=rig.world))
        return made[0]

    out, err = io.StringIO(), io.StringIO()
    try:
        status = main(["--backend", "ev3", "--sysfs-root", str(tmp_path / "sys"), "--once",
                       "--gains", GAINS, "--log-dir", str(tmp_path / "logs")],
                      hardware_factory=factory, out=out, err=err)
    finally:
        rig.world.close()
    assert status == 0, (out.getvalue(), err.getvalue())
    assert "obstacle" in out.getvalue() or "time_limit" in out.getvalue()
    assert len(os.listdir(str(tmp_path / "logs"))) == 1
    assert rig.world.bike.truth().travelled_m > 2.0


def _start_ride_process(tmp_path, time_limit, spawn):
    import sys

    from ev3bike.testing.sysfs_tree import build_tree

    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)
    logs = tmp_path / "logs"
    # These rides run in real time: on a loaded test machine ten late ticks in a row
    # would (rightly) stop them for overruns, which is not what these tests are about.
    with open(GAINS) as f:
        text = f.read()
    assert re.search(r"^  overrun_limit: \d+", text, re.M)
    gains_path = str(tmp_path / "gains.yaml")
    with open(gains_path, "w") as f:
        f.write(re.sub(r"^  overrun_limit: \d+", "  overrun_limit: 100000", text, flags=re.M))
    # the conftest's spawn: a process a failed assertion leaves running is killed at teardown
    child = spawn([sys.executable, "-m", "ev3bike", "--backend", "ev3", "--sysfs-root", tree.root, "--once",
                   "--gains", gains_path, "--log-dir", str(logs), "--time-limit", str(time_limit)], cwd=str(tmp_path))
    return tree, logs, child


def test_ride_process_on_a_still_fake_tree(tmp_path, spawn):
    """A real process on the ev3 backend over a tree nobody moves: calibrates, rides 0.2 s, stops, exit 0."""
    tree, logs, child = _start_ride_process(tmp_path, 0.2, spawn)
    status, out, err = child.finish(timeout_s=60)
    assert status == 0, (out, err)
    assert "Traceback" not in err
    for role in ("steer", "drive", "kickstand"):
        assert tree[role].read("duty_cycle_sp") == "0"
        assert tree[role].read("command") == "stop"
    (log,) = os.listdir(str(logs))
    rows, comments = read_log(str(logs / log))
    assert [r["phase"] for r in rows][-1] == "stop" and comments[-1].startswith("# end: reason=time_limit")


def test_ride_process_survives_a_gyro_pulled_mid_ride(tmp_path, spawn):
    """A device directory removed under a running process: it stops, motors off, a log, no traceback."""
    import time

    from ev3bike.testing.sysfs_tree import unplug_device

    tree, logs, child = _start_ride_process(tmp_path, 10, spawn)
    child.wait_until(lambda: logs.is_dir() and os.listdir(str(logs)), timeout_s=30, what="the ride's log")
    time.sleep(0.5)                     # the ride is calibrating now
    assert child.proc.poll() is None
    unplug_device(tree["gyro0"].path)
    status, out, err = child.finish(timeout_s=60)
    assert status == 1, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    assert "device_lost" in out and "in2" in out
    for role in ("steer", "drive", "kickstand"):
        assert tree[role].read("duty_cycle_sp") == "0"
        assert tree[role].read("command") == "stop"
    (log,) = os.listdir(str(logs))
    rows, comments = read_log(str(logs / log))
    assert rows and comments[-1].startswith("# end: reason=device_lost") and "in2" in comments[-1]
