"""The ev3 backend: real python-ev3dev2 over a fake sysfs tree, the simulated bike behind the files."""
import os

import pytest

from hal_rig import hardware
from ev3bike.errors import ConfigError
from ev3bike.hal.ev3 import STOP_ACTIONS, Ev3Hardware
from ev3bike.hal.interface import DeviceLost
from ev3bike.sim import WorldConfig


def first_line(path):
    with open(path, "rb") as f:
        return f.read().split(b"\n", 1)[0].decode()


def ride(rig, ticks, steer_pct=5, drive_pct=60, kick_pct=0, period=0.01):
    """A few ticks of what the runtime does; returns the backend's readings and the world's at each tick."""
    hw = rig.hw
    rows = []
    hw.set_drive_pct(drive_pct)
    hw.set_kick_pct(kick_pct)
    for k in range(1, ticks + 1):
        hw.sleep_until(k * period)
        mine = (hw.gyro_dps(), hw.steer_deg(), hw.drive_deg(), hw.kick_deg(), hw.dist_mm(), hw.battery_uv())
        truth = rig.bike.read()
        rows.append((mine, truth))
        hw.set_steer_pct(steer_pct)
    return rows


def test_open_configures_devices_through_ev3dev2(make_rig):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    tree = rig.tree
    # ev3dev2 writes without truncating ("hold" over "coast\n" leaves "holdt\n");
    # the fake kernel reads such a write back as sysfs would, at the next step.
    files = rig.world.motor_files()
    assert files == {"steer": (0, "run-direct"), "drive": (0, "run-direct"), "kickstand": (0, "run-direct")}
    assert first_line(tree["gyro0"].attr("mode")) == "GYRO-RATE"
    assert first_line(tree["ultrasonic"].attr("mode")) == "US-DIST-CM"
    for role in ("steer", "drive", "kickstand"):
        assert first_line(tree[role].attr("stop_action")) == STOP_ACTIONS[role]
        assert first_line(tree[role].attr("duty_cycle_sp")) == "0"
    info = rig.hw.describe()
    assert info["backend"] == "ev3" and info["hw_steer"].startswith("outA ")
    assert "motor0" in info["hw_steer"] and info["hw_gyro1"].startswith("in2 ")


def test_readings_are_the_simulated_bikes(make_rig):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    rows = ride(rig, 120)
    for mine, truth in rows:
        assert mine == (truth.gyro_dps[0], truth.steer_deg, truth.drive_deg, truth.kick_deg,
                        truth.dist_mm, truth.battery_uv)
    # The duties reached the bike: it rolled and the steer moved.
    assert rows[-1][1].drive_deg > 50
    assert rows[-1][1].steer_deg != 0
    assert isinstance(rows[-1][0][0], int)


def test_signs_from_the_config_are_honoured(make_rig):
    plus = make_rig(name="plus")
    minus_cfg = hardware(steer={"port": "outC", "sign": -1, "gear": 1.0},
                         drive={"port": "outA", "sign": -1, "wheel_radius_m": 0.041},
                         kickstand={"port": "outB", "sign": -1},
                         gyros=[{"port": "in1", "sign": -1}], ultrasonic={"port": "in3"})
    minus = make_rig(minus_cfg, name="minus")
    for rig in (plus, minus):
        rig.hw.open(rig.hardware_config)
    rows_plus = ride(plus, 80, steer_pct=7, kick_pct=10)
    rows_minus = ride(minus, 80, steer_pct=7, kick_pct=10)
    # Same seed, same commands in the bike's signs: the same ride, whatever the mounting.
    assert [r[0] for r in rows_plus] == [r[0] for r in rows_minus]
    # ... while the raw files of the reversed devices hold the negated values.
    t = minus.bike.read()
    assert t.steer_deg != 0 and t.drive_deg != 0 and t.kick_deg != 0
    assert int(first_line(minus.tree["steer"].attr("position"))) == -t.steer_deg
    assert int(first_line(minus.tree["drive"].attr("position"))) == -t.drive_deg
    assert int(first_line(minus.tree["kickstand"].attr("position"))) == -t.kick_deg
    assert int(first_line(minus.tree["gyro0"].attr("value0"))) == -t.gyro_dps[0]
    assert first_line(minus.tree["steer"].attr("duty_cycle_sp")) == "-7"
    assert first_line(minus.tree["drive"].attr("duty_cycle_sp")) == "-60"
    # The ports came from the config too.
    assert minus.tree["steer"].port == "outC"
    assert first_line(minus.tree["steer"].attr("address")) == "ev3-ports:outC"
    assert "outC" in minus.hw.describe()["hw_steer"]


def test_two_gyros_are_averaged(make_rig):
    cfg = hardware(gyros=[{"port": "in2", "sign": 1}, {"port": "in3", "sign": -1}])
    rig = make_rig(cfg, world_config=WorldConfig(gyro_offsets_dps=(3.0, -8.0)))
    rig.hw.open(cfg)
    rows = ride(rig, 50)
    for mine, truth in rows:
        assert truth.gyro_dps[0] != truth.gyro_dps[1]        # the offsets make them differ
        assert mine[0] == pytest.approx((truth.gyro_dps[0] + truth.gyro_dps[1]) / 2.0)
        assert isinstance(mine[0], float)
    # The second gyro is mounted reversed: its raw file holds the negated reading.
    assert int(first_line(rig.tree["gyro1"].attr("value0"))) == -rig.bike.gyro_dps(1)


@pytest.mark.parametrize("gyros", [[{"port": "in2", "sign": 1}],
                                   [{"port": "in2", "sign": 1}, {"port": "in3", "sign": -1}]])
def test_gyro_steer_reads_what_gyro_dps_and_steer_deg_read(make_rig, gyros):
    # the tick's first two reads in one call (one gyro: the ev3 backend's own; two: Hardware's)
    cfg = hardware(gyros=gyros)
    rig = make_rig(cfg, world_config=WorldConfig(gyro_offsets_dps=(3.0, -8.0)[:len(gyros)]))
    rig.hw.open(cfg)
    hw = rig.hw
    hw.set_drive_pct(60)
    for k in range(1, 60):
        hw.sleep_until(k * 0.01)
        both = hw.gyro_steer()
        assert both == (hw.gyro_dps(), hw.steer_deg())
        truth = rig.bike.read()
        assert both[1] == truth.steer_deg
        hw.set_steer_pct(5 if k % 20 < 10 else -5)
    assert "gyro_steer" in hw.__dict__ if len(gyros) == 1 else "gyro_steer" not in hw.__dict__
    hw.close()
    with pytest.raises(DeviceLost):
        hw.gyro_steer()         # closed: not the last open's fds


def test_missing_device_at_open_names_the_port(make_rig):
    rig = make_rig()
    rig.world.unplug("in4")
    with pytest.raises(DeviceLost, match=r"ultrasonic sensor on port in4 not found"):
        rig.hw.open(rig.hardware_config)
    # The motors opened before the failure were stopped again.
    files = rig.world.motor_files()
    assert all(files[role] == (0, "stop") for role in ("steer", "drive", "kickstand"))
    rig.hw.stop_all()       # safe after a failed open


def test_wrong_kind_of_motor_is_not_found(make_rig):
    # A large motor where the steer (medium) motor should be.
    rig = make_rig(hardware(steer={"port": "outB", "sign": 1, "gear": 1.0},
                            drive={"port": "outA", "sign": 1, "wheel_radius_m": 0.041}))
    cfg = hardware(steer={"port": "outA", "sign": 1, "gear": 1.0},
                   drive={"port": "outB", "sign": 1, "wheel_radius_m": 0.041})
    with pytest.raises(DeviceLost, match=r"steer motor \(MediumMotor\) on port outA not found"):
        rig.hw.open(cfg)


def test_a_gyro_where_the_ultrasonic_sensor_should_be_is_not_found(make_rig):
    # The ultrasonic sensor is found as a Sensor restricted to the ultrasonic drivers: a gyro on its port
    # is refused as UltrasonicSensor refused it.
    rig = make_rig(hardware(gyros=[{"port": "in2", "sign": 1}, {"port": "in4", "sign": 1}],
                            ultrasonic={"port": "in1"}))
    with pytest.raises(DeviceLost, match=r"ultrasonic sensor on port in4 not found"):
        rig.hw.open(hardware())


@pytest.mark.parametrize("port, role, read", [
    ("outA", "steer motor", "steer_deg"),
    ("outB", "drive motor", "drive_deg"),
    ("in2", "gyro", "gyro_dps"),
    ("in2", "gyro", "gyro_steer"),
    ("outA", "steer motor", "gyro_steer"),
    ("in4", "ultrasonic sensor", "dist_mm"),
    ("power_supply", "battery", "battery_uv"),
])
def test_unplugged_device_raises_device_lost_naming_it(make_rig, port, role, read):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    ride(rig, 10)
    rig.world.unplug(port)
    assert not os.path.exists(rig.tree.devices[port].path)
    with pytest.raises(DeviceLost) as info:
        getattr(rig.hw, read)()
    assert ("%s on port %s lost" % (role, port)) in str(info.value)


def test_stop_all_after_unplug_stops_the_remaining_motors(make_rig):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    ride(rig, 30, steer_pct=12, drive_pct=80, kick_pct=20)
    assert rig.world.motor_files()["drive"] == (80, "run-direct")
    rig.world.unplug("outD")
    rig.hw.stop_all()
    rig.hw.stop_all()       # twice: still fine
    assert rig.world.motor_files() == {"steer": (0, "stop"), "drive": (0, "stop")}
    rig.hw.close()
    rig.hw.close()


def test_oserror_becomes_device_lost(make_rig):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    os.close(rig.hw._steer_pos_fd)          # what an ENODEV/EBADF from sysfs looks like to the backend
    with pytest.raises(DeviceLost, match=r"steer motor on port outA lost: .*errno"):
        rig.hw.steer_deg()


def test_duty_is_clamped_and_unchanged_duties_not_rewritten(make_rig):
    rig = make_rig()
    rig.hw.open(rig.hardware_config)
    path = rig.tree["steer"].attr("duty_cycle_sp")
    rig.hw.set_steer_pct(250)
    assert first_line(path) == "100"
    rig.hw.set_steer_pct(-5)
    assert first_line(path) == "-5"
    with open(path, "w") as f:               # somebody else wrote it
        f.write("33\n")
    rig.hw.set_steer_pct(-5)                 # unchanged: no write
    assert first_line(path) == "33"


@pytest.mark.parametrize("change, key", [
    ({"gyros": []}, "hardware.gyros"),
    ({"gyros": [{"port": "in1"}, {"port": "in2"}, {"port": "in3"}]}, "hardware.gyros"),
    ({"steer": {"port": "outA", "sign": 2, "gear": 1.0}}, "hardware.steer.sign"),
    ({"ultrasonic": {}}, "hardware.ultrasonic.port"),
    ({"kickstand": {"port": "outA", "sign": 1}}, "hardware"),
])
def test_bad_hardware_section_is_refused_before_any_device_is_touched(make_rig, change, key):
    rig = make_rig()
    with pytest.raises(ConfigError) as info:
        rig.hw.open(hardware(**change))
    assert info.value.key == key
    assert rig.world.motor_files() == {"steer": (0, None), "drive": (0, None), "kickstand": (0, None)}


def test_default_clock_is_monotonic():
    hw = Ev3Hardware()
    t0 = hw.now()
    hw.sleep_until(t0 + 0.02)
    assert hw.now() >= t0 + 0.02
    hw.sleep_until(t0)          # in the past: at once
    assert hw.sysfs_root == "/sys"


def test_ev3_module_imports_no_ev3dev2_until_open():
    import subprocess
    import sys
    code = ("import sys, ev3bike.hal.ev3; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('ev3dev2', 'numpy', 'yaml')))")
    out = subprocess.check_output([sys.executable, "-c", code], text=True)
    assert out.strip() == "[]"


def test_open_imports_no_ev3dev2_module_a_ride_does_not_use(tmp_path):
    """``ev3dev2.sensor.lego`` imports ``ev3dev2.button``, which imports ``evdev`` and ``array``: the backend
    finds its sensors with ``ev3dev2.sensor.Sensor`` and the runtime reads the buttons itself. (``array`` is
    not checked: the test process imports it for other reasons.)"""
    import subprocess
    import sys
    code = ("import sys\n"
            "from ev3bike.hal.ev3 import Ev3Hardware\n"
            "from ev3bike.testing.sysfs_tree import build_tree\n"
            "from hal_rig import HARDWARE\n"
            "build_tree(%r, HARDWARE)\n"
            "hw = Ev3Hardware(sysfs_root=%r)\n"
            "hw.open(HARDWARE)\n"
            "print(hw.describe()['hw_ultrasonic'])\n"
            "hw.close()\n"
            "print(sorted(m for m in sys.modules if m in ('ev3dev2.sensor.lego', 'ev3dev2.button', 'evdev')))\n"
            % (str(tmp_path), str(tmp_path)))
    out = subprocess.check_output([sys.executable, "-c", code], text=True,
                                  cwd=os.path.dirname(os.path.abspath(__file__))).splitlines()
    assert out[0].startswith("in4 ") and out[0].endswith(" lego-ev3-us")
    assert out[1] == "[]"


def test_missing_ev3dev2_is_a_one_line_user_error(tmp_path):
    import subprocess
    import sys
    code = ("import sys; sys.modules['ev3dev2'] = None\n"
            "from ev3bike.errors import UserError\n"
            "from ev3bike.hal.ev3 import Ev3Hardware\n"
            "from hal_rig import HARDWARE\n"
            "try:\n"
            "    Ev3Hardware(sysfs_root=%r).open(HARDWARE)\n"
            "except UserError as exc:\n"
            "    print('UserError:', exc)\n" % str(tmp_path))
    out = subprocess.check_output([sys.executable, "-c", code], text=True,
                                  cwd=os.path.dirname(os.path.abspath(__file__)))
    assert out.startswith("UserError: the ev3 backend needs python-ev3dev2")
