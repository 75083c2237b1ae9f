"""Whole rides of the real runtime on the ev3 backend: real python-ev3dev2, a fake sysfs tree, the simulated bike."""
import copy
import csv
import os

import pytest

from conftest import Rig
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
            result = Ride(rig.hw, g, str(tmp_path / name / "logs")).run()
        finally:
            rig.close()
        assert not result.fault, result
        logs.append(read_log(result.log_path)[0])
    assert logs[0] == logs[1]


def test_same_ride_as_the_fake_backend(tmp_path, gains):
    """The sysfs path adds nothing and loses nothing: same seed, same log rows as FakeHardware."""
    from ev3bike.hal.fake import FakeHardware

    rig = Rig(tmp_path / "sys", gains.hardware, seed=0)
    try:
        rig.hw.open(gains.hardware)
        via_sysfs = Ride(rig.hw, gains, str(tmp_path / "a")).run()
    finally:
        rig.close()
    fake = FakeHardware(seed=0)
    fake.open(gains.hardware)
    direct = Ride(fake, gains, str(tmp_path / "b")).run()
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
