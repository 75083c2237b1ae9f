"""``--world``, ``--unplug``, ``--obstacle-m`` and ``--time-limit`` are checked before the ride.

Before the fix ``initial_steer_deg=.nan`` wrote a log and then stopped with "error
(ValueError ...)"; ``initial_lean_deg=[1,2]`` was a TypeError, ``steer_stop_nm_per_rad=-1``
a math domain error, ``--time-limit inf`` and ``--obstacle-m 1e308`` OverflowErrors;
negative noises, resistances and rates, three gyro offsets for one gyro and
``--unplug gyro@nan`` were accepted.
"""
import io
import os

import pytest

from ev3bike.errors import ConfigError
from ev3bike.onboard.main import main
from ev3bike.sim.config import WorldConfig, field_kind, parse_setting


def ride(tmp_path, *extra):
    logs = tmp_path / "logs"
    err = io.StringIO()
    status = main(["--once", "--backend", "fake", "--time-limit", "4", "--log-dir", str(logs)] + list(extra),
                  out=io.StringIO(), err=err, stdin=io.StringIO(""))
    return status, err.getvalue(), logs


@pytest.mark.parametrize("option,value,words", [
    ("--world", "initial_steer_deg=.nan", "--world initial_steer_deg: expected a finite number"),
    ("--world", "initial_lean_deg=[1,2]", "--world initial_lean_deg: expected a finite number"),
    ("--world", "initial_lean_deg=80", "initial_lean_deg: must be within"),
    ("--world", "steer_stop_nm_per_rad=-1", "steer_stop_nm_per_rad: must be > 0"),
    ("--world", "ultrasonic_noise_mm=-1", "ultrasonic_noise_mm: must be >= 0"),
    ("--world", "battery_r0_ohm=-0.1", "battery_r0_ohm: must be >= 0"),
    ("--world", "kick_rate_dps_per_pct=-10", "kick_rate_dps_per_pct: must be > 0"),
    ("--world", "gyro_offsets_dps=[1,2,3]", "gyro_offsets_dps: one offset per gyro"),
    ("--world", "gyro_offsets_dps=[1,2]", "2 offsets for 1 gyro"),
    ("--world", "torque_noise_power=1e-7", "torque_noise_power: expected a list [a, b]"),
    ("--world", "substep_s=1e-300", "substep_s: must be in"),
    ("--world", "substep_s=0.0025", "substep_s: must be in [1e-05, 0.002] s"),   # coarser than the plant steps
    ("--world", "battery_full_v=1e300", "battery_full_v"),
    ("--unplug", "gyro@nan", "--unplug gyro: expected a finite time"),
    ("--obstacle-m", "1e308", "--obstacle-m: must be in"),
    ("--time-limit", "inf", "argument --time-limit: must be in"),
    ("--time-limit", "1e308", "argument --time-limit: must be in"),
])
def test_a_bad_value_is_refused_before_the_ride(tmp_path, capsys, option, value, words):
    status, err, logs = ride(tmp_path, option, value)
    err += capsys.readouterr().err          # argparse's usage errors go to the process's stderr
    lines = [line for line in err.splitlines() if "error" in line]
    assert status == 2 and len(lines) == 1 and words in lines[0], err
    assert not os.path.exists(str(logs))        # refused before a log was opened


def test_good_values_ride(tmp_path):
    status, err, logs = ride(tmp_path, "--world", "substep_s=1e-3", "--world", "torque_noise_power=[1e-7, 2e-7]",
                             "--world", "gyro_offsets_dps=0.5", "--world", "gyro_noise_hold_s=none",
                             "--world", "initial_lean_deg=-1.5")
    assert status == 0, err
    assert len(os.listdir(str(logs))) == 1


def test_the_kinds_come_from_the_fields_own_types():
    assert field_kind("initial_lean_deg") == (False, None)
    assert field_kind("steer_stop_deg") == (True, None)
    assert field_kind("torque_noise_power") == (False, 2)
    assert field_kind("gyro_offsets_dps") == (True, Ellipsis)
    assert parse_setting("steer_stop_deg=none") == ("steer_stop_deg", None)
    assert parse_setting("gyro_offsets_dps=[0.1, -0.2]") == ("gyro_offsets_dps", (0.1, -0.2))
    with pytest.raises(ConfigError, match="expected a finite number, got 'none'"):
        parse_setting("initial_lean_deg=none")
    with pytest.raises(ConfigError, match="not a simulated-world parameter"):
        parse_setting("initial_lean=1")
    # every field of the dataclass is settable by its own type: no second list to forget
    for f in WorldConfig.__dataclass_fields__:
        optional, shape = field_kind(f)
        default = getattr(WorldConfig(), f)
        if default is None:
            assert optional
        elif shape is not None:
            assert isinstance(default, tuple)
