"""The fake backend: the simulated bike behind the HAL, on a simulated clock."""
import argparse
import math

import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.sim.backend import FakeHardware, add_arguments, from_args, parse_obstacle, redact_argv
from ev3bike.hal.interface import DeviceLost, Hardware

HARDWARE = {"steer": {"port": "outA", "sign": 1, "gear": 1.0},
            "drive": {"port": "outB", "sign": 1, "wheel_radius_m": 0.041},
            "kickstand": {"port": "outD", "sign": 1},
            "gyros": [{"port": "in2", "sign": 1}],
            "ultrasonic": {"port": "in4"}}


def opened(**kwargs):
    hw = FakeHardware(**kwargs)
    hw.open(HARDWARE)
    return hw


def test_it_is_a_hardware_whose_clock_is_simulated():
    hw = opened(seed=1)
    assert isinstance(hw, Hardware) and hw.name == "fake"
    assert hw.now() == 0.0
    hw.sleep_until(0.5)
    assert hw.now() == 0.5 and hw.world.t == pytest.approx(0.5)
    hw.sleep_until(0.2)                      # in the past: returns at once
    assert hw.now() == 0.5


def test_readings_are_ints_in_device_units():
    hw = opened(seed=2, obstacle_m=1.5)
    hw.set_kick_pct(-20)
    hw.set_drive_pct(90)
    hw.sleep_until(1.0)
    for value in (hw.gyro_dps(), hw.steer_deg(), hw.drive_deg(), hw.kick_deg(), hw.dist_mm(), hw.battery_uv()):
        assert isinstance(value, int)
    assert 1500 - hw.dist_mm() == pytest.approx(1000 * hw.world.truth().travelled_m, abs=1)
    assert hw.drive_deg() > 0 and hw.kick_deg() < 0
    assert 7.0e6 < hw.battery_uv() < 8.0e6


def test_sleep_until_rides_with_the_duties_last_written():
    a, b = opened(seed=3), opened(seed=3)
    a.set_drive_pct(90)
    a.sleep_until(1.0)
    b.set_drive_pct(90)
    for k in range(1, 101):                  # same duties, written again every tick
        b.sleep_until(k * 0.01)
        b.set_drive_pct(90)
    assert a.drive_deg() == b.drive_deg() and a.gyro_dps() == b.gyro_dps()


def test_duties_are_checked():
    hw = opened()
    with pytest.raises(ValueError, match="steer"):
        hw.set_steer_pct(101)
    with pytest.raises(TypeError, match="drive"):
        hw.set_drive_pct(0.5)


def test_two_gyros_read_their_mean():
    hw = FakeHardware(seed=4)
    hw.open(dict(HARDWARE, gyros=[{"port": "in2", "sign": 1}, {"port": "in3", "sign": 1}]))
    assert hw.world.n_gyros == 2
    values = []
    for k in range(1, 200):
        hw.sleep_until(0.01 * k)
        values.append(hw.gyro_dps())
    assert all(isinstance(v, float) for v in values)
    assert any(v != int(v) for v in values)  # the two disagree now and then: a half


def test_describe_names_the_backend_and_seed_only():
    hw = opened(seed=17, effects=["deadzone:width=0.1"], obstacle_m=None)
    info = hw.describe()
    assert info == {"backend": "fake", "seed": "17"}
    assert "deadzone" not in repr(info)


def test_stop_all_and_close_stop_every_motor_and_never_raise():
    hw = opened(unplug={"steer": 0.0})
    hw.world.set_duties(steer_pct=50, drive_pct=90, kick_pct=30)
    hw.stop_all()
    hw.stop_all()
    assert (hw.world.steer_pct, hw.world.drive_pct, hw.world.kick_pct) == (0, 0, 0)
    hw.close()


def test_an_unplugged_device_raises_device_lost_from_its_time_on():
    hw = opened(unplug={"gyro": 0.5})
    hw.sleep_until(0.49)
    hw.gyro_dps()
    hw.steer_deg()
    hw.sleep_until(0.5)
    with pytest.raises(DeviceLost, match="gyro"):
        hw.gyro_dps()
    hw.steer_deg()                            # the others still answer
    with pytest.raises(ConfigError, match="unplug"):
        FakeHardware(unplug={"toaster": 1.0})


# every read of the fake backend and the device it reads (the reads skip the access's call where nothing can
# happen in it: no cost, nothing unplugged; these pin that each still meets its device where something can)
READS = [("gyro_dps", "gyro"), ("steer_deg", "steer"), ("drive_deg", "drive"), ("kick_deg", "kickstand"),
         ("dist_mm", "ultrasonic"), ("battery_uv", "battery")]


@pytest.mark.parametrize("read, device", READS)
def test_every_read_finds_its_device_unplugged(read, device):
    with pytest.raises(DeviceLost, match=device):
        getattr(opened(unplug={device: 0.0}), read)()
    other = "battery" if device != "battery" else "gyro"
    getattr(opened(unplug={other: 0.0}), read)()         # another device's unplug leaves it be


@pytest.mark.parametrize("read, device", READS)
def test_every_read_takes_the_access_cost(read, device):
    from ev3bike.sim import WorldConfig
    hw = opened(access_cost_s=0.001, config=WorldConfig(steer_latency_s=0.0))
    getattr(hw, read)()
    getattr(hw, read)()
    assert hw.now() == pytest.approx(0.002)


def test_each_open_is_a_fresh_ride_on_the_kickstand():
    hw = opened(seed=5)
    hw.set_drive_pct(90)
    hw.sleep_until(2.0)
    first = hw.drive_deg()
    hw.stop_all()
    hw.open(HARDWARE)
    assert hw.now() == 0.0 and hw.drive_deg() == 0
    hw.set_drive_pct(90)
    hw.sleep_until(2.0)
    assert hw.drive_deg() == pytest.approx(first, abs=2)     # same physics, its own noise


def test_access_cost_moves_the_clock():
    from ev3bike.sim import WorldConfig
    hw = opened(access_cost_s=0.001, config=WorldConfig(steer_latency_s=0.0))
    hw.gyro_dps()
    hw.steer_deg()
    hw.set_steer_pct(0)
    assert hw.now() == pytest.approx(0.003)


def test_a_steer_duty_acts_at_the_latency_after_the_tick_began():
    from ev3bike.sim import WorldConfig
    from ev3bike.sim.config import STEER_LATENCY_S
    assert FakeHardware().config.steer_latency_s == STEER_LATENCY_S > 0      # the brick's, by default
    runs = {}
    for latency in (0.0, 0.004, 0.006):
        hw = opened(seed=1, config=WorldConfig(steer_latency_s=latency))
        hw.sleep_until(0.01)
        hw.set_steer_pct(80)
        assert hw.now() == pytest.approx(0.01 + latency)       # the runtime reads the moment it wrote
        hw.sleep_until(0.02)
        runs[latency] = hw.world.state[3]          # the steer rate, rad/s
    # the later the duty acts, the less steer rate it has built by the tick's end
    assert runs[0.0] > runs[0.004] > runs[0.006] > 0


def _steer_step(latency, substep_s):
    """The fork's state 10 ms after a tick wrote duty 80 at ``latency`` (scrub off: the fork free at rest),
    and the world's time at the write."""
    from ev3bike.sim import WorldConfig
    hw = opened(seed=1, config=WorldConfig(steer_latency_s=latency, substep_s=substep_s, scrub_torque_nm=0.0))
    hw.sleep_until(0.01)
    hw.set_steer_pct(80)
    written = (hw.world.t, hw.world.steer_pct)
    hw.sleep_until(0.02)
    return written, [float(v) for v in hw.world.state[:4]]


def test_a_latency_between_two_substeps_acts_at_that_instant():
    """3 ms on the 2-ms grid: the duty reaches the plant at 13 ms, not at the nearest substep (12 or 14 ms).

    The world's clock is at the write's instant when the duty is set, and the fork 10 ms later is
    that of a 0.1-ms grid (where 3 ms is a grid point) to within a tenth of what 1 ms earlier or
    later makes: the substep that straddles the instant is two RK4 steps.
    """
    (t_write, pct), exact = _steer_step(0.003, 0.002)
    assert pct == 80 and t_write == pytest.approx(0.013, abs=1e-12)
    _, fine = _steer_step(0.003, 0.0001)
    for latency in (0.002, 0.004):
        (t_other, _), other = _steer_step(latency, 0.002)
        assert t_other == pytest.approx(0.01 + latency, abs=1e-12)
        for i in (1, 3):                                  # the steer angle and rate
            assert abs(exact[i] - fine[i]) < 0.1 * abs(other[i] - fine[i])


def test_a_ride_at_3_ms_is_neither_the_2_nor_the_4_ms_ride(tmp_path):
    """Through the runtime: every steer write of the 3-ms ride logs 3000 us, and what the bike read
    and did (readings, duties, estimates; the tick's timing columns aside) is neither neighbour's on
    the grid (the 3-ms ride rode 4 ms before)."""
    from ev3bike.logs import read_log
    from ev3bike.onboard.main import main
    import io
    rows = {}
    for us in (2000, 3000, 4000):
        logs = tmp_path / str(us)
        assert main(["--once", "--backend", "fake", "--seed", "3", "--obstacle-m", "none", "--time-limit", "2",
                     "--world", "steer_latency_s=%g" % (us * 1e-6), "--log-dir", str(logs)],
                    out=io.StringIO(), err=io.StringIO()) == 0
        log = read_log(str(next(logs.glob("*.csv"))))
        latency = log.columns["steer_latency_us"]
        assert set(latency[latency >= 0].tolist()) == {us}
        rows[us] = [tuple(log.columns[c].tolist()) for c in ("gyro_dps", "steer_deg", "steer_pct", "u_ppm",
                                                              "theta_urad", "delta_urad", "delta_dot_uradps")]
    assert rows[3000] != rows[2000] and rows[3000] != rows[4000]


def test_a_replayed_brick_latency_is_ridden_as_logged(tmp_path):
    """A brick's 1.3 ms (between the grid's 0 and 2 ms): the duty acts at 1.3 ms after the tick."""
    from ev3bike.sim import WorldConfig
    hw = opened(seed=1, steer_latencies_s=[0.0013, 0.0035], config=WorldConfig())
    for k, latency in ((1, 0.0013), (2, 0.0035)):
        hw.sleep_until(0.01 * k)
        hw.set_steer_pct(30)
        assert hw.world.t == pytest.approx(0.01 * k + latency, abs=1e-12)
        assert hw.world.steer_deg() == hw.steer_deg()     # a read at the write's instant reads that state


@pytest.mark.parametrize("substep_s", [0.002, 0.001])
def test_a_delay_off_the_grid_is_a_write_that_much_later(substep_s):
    """A delay effect of 20.1 ms (a lab fit's, off the grid): the duty written at 10 ms reaches
    the plant at 30.1 ms, exactly: the bike is, float for float, one without the effect whose duty is
    written at 30.1 ms (the world delays the duty itself where the effect's line of whole substeps
    would round it: World._delayed_duties), on the substeps of a ride without it (2 ms, the world's
    default: the line's 1 ms is not needed) or finer ones asked for. The battery's load takes the
    duty as written."""
    from ev3bike.sim import World, WorldConfig
    config = WorldConfig(obstacle_m=None, substep_s=substep_s)
    delayed = World("lego", config, effects=["delay:delay_s=0.0201"], seed=2)
    late = World("lego", config, seed=2)
    for w in (delayed, late):
        w.set_duties(kick_pct=-20)
    assert delayed.dt == late.dt == substep_s
    for k in range(1, 8):
        for w in (delayed, late):
            if w is delayed and k == 2:
                w.set_duties(steer_pct=80)                     # at 10 ms
            if w is late and k == 4:
                w.advance_exactly_to(0.0301)
                w.set_duties(steer_pct=80)
            w.advance_to(k * 0.01)
        assert delayed.truth()[1:5] == late.truth()[1:5], k           # lean, steer and their rates
        assert delayed.read()[:2] == late.read()[:2], k              # the gyro and the steer encoder
    assert delayed.truth().steer_rate_rps != 0.0


def test_a_delay_on_the_grid_rides_alike_by_its_line_or_delayed_by_the_world(monkeypatch):
    """20 ms (whole substeps): the effect's line (the path a world takes where an effect before the
    delay does not commute with it, made to take it here) and the world's own delay give the same
    bike, float for float, with a lag and a dead zone before it, on the line's 1-ms substeps (the
    world's own delay takes the 2-ms ones where it is not asked for finer)."""
    from ev3bike.sim import World, WorldConfig
    effects = ["lag:tau_s=0.03", "deadzone:width=0.05", "delay:delay_s=0.02"]
    assert World("lego", WorldConfig(obstacle_m=None), effects=effects).dt == 0.002
    world = World("lego", WorldConfig(obstacle_m=None, substep_s=0.001), effects=effects, seed=6)
    monkeypatch.setattr(World, "_before_delay_not_commuting", lambda self: self.effects[0])
    line = World("lego", WorldConfig(obstacle_m=None), effects=effects, seed=6)
    assert len(line.plant.effects) == 3 and len(world.plant.effects) == 2
    assert line.dt == world.dt == 0.001
    for k in range(1, 301):
        for w in (line, world):
            w.set_duties(steer_pct=int(round(30 * math.sin(k / 7.0))), drive_pct=90, kick_pct=-20)
            w.advance_to(k * 0.01)
        assert line.truth() == world.truth() and line.read() == world.read(), k


def test_a_replayed_brick_latency_is_ridden_exactly_with_a_delay_too():
    """--latency-log's 1.3 ms with a 20-ms delay effect: the duty reaches the plant at 21.3 ms."""
    hw = opened(seed=1, effects=["delay:delay_s=0.02"], steer_latencies_s=[0.0013])
    hw.sleep_until(0.01)
    hw.set_steer_pct(50)
    assert hw.world.t == pytest.approx(0.0113, abs=1e-12)
    hw.sleep_until(0.03)
    hw.world.advance_exactly_to(0.0313 - 1e-6)
    before = hw.world.truth().steer_rate_rps
    hw.world.advance_exactly_to(0.0313 + 2e-4)
    assert abs(hw.world.truth().steer_rate_rps - before) > 1e-3          # the duty acts from 31.3 ms


def test_an_effect_that_does_not_commute_with_an_off_grid_delay_is_refused():
    """The battery's effect before a delay (the voltage at the write, not at the delay's end) cannot be
    moved behind it: refused in one line naming it, before anything moves."""
    from ev3bike.sim import World
    with pytest.raises(ConfigError, match=r"^effect battery: comes before a delay off") as e:
        World("lego", effects=["battery", "delay:delay_s=0.0205"])
    assert "\n" not in str(e.value)
    World("lego", effects=["delay:delay_s=0.0205", "battery", "deadzone:width=0.05"])     # after it: taken


def test_a_delay_rides_on_the_substeps_of_a_ride_without_it_whose_error_it_has():
    """Since session 9 a delay the world takes itself rides on the 2-ms substeps (its line's 1 ms,
    which it rode before, is not needed): the world's discretisation of every other ride. Over 6 s
    open loop (on the kickstand, then driving at 90 %, a steer duty of +-30 %), against the same
    world on 0.1-ms substeps: the 2-ms world is about twice as far from it as the 1-ms one (first
    order: the stand's, scrub's and stop's torques and the speed are held over a substep; measured
    2.06-2.25x, at most 10 % of a state's range, the lean rate's), and about as far as the 2-ms
    world without the delay is from its own reference (measured 1.02-1.38x)."""
    import numpy as np
    from ev3bike.sim import World, WorldConfig

    def ride(substep_s, effects):
        w = World("lego", WorldConfig(obstacle_m=None, substep_s=substep_s), effects=effects, seed=3)
        out = []
        for k in range(1, 601):
            w.set_duties(steer_pct=int(round(30 * math.sin(k / 7.0))), drive_pct=90 if k > 100 else 0, kick_pct=-20)
            w.advance_to(k * 0.01)
            out.append(w.truth()[1:5])
        return np.array(out)

    def error(substep_s, effects, reference):
        return np.max(np.abs(ride(substep_s, effects) - reference), axis=0) / np.max(np.abs(reference), axis=0)

    delay = ["delay:delay_s=0.02"]
    fine, fine_none = ride(0.0001, delay), ride(0.0001, [])
    two, one, none = error(0.002, delay, fine), error(0.001, delay, fine), error(0.002, [], fine_none)
    assert World("lego", effects=delay).dt == 0.002
    assert np.all(two <= 2.5 * one) and np.all(two >= 1.5 * one)      # first order: twice the 1-ms error
    assert np.all(two <= 1.6 * none) and np.all(two <= 0.12)


def test_a_delay_line_finer_than_its_resolution_is_refused_where_it_would_shorten_the_delay():
    """A delay's line holds whole substeps of 0.5 ms and more (its states sized for that): where the
    plant keeps it (a battery effect before the delay) a finer substep_s is refused in one line naming
    the key and the effect, before anything moves; a Plant stepped that finely directly refuses it at
    its first substep (it shortened the delay to what the line held, without a word, until session 9)."""
    from ev3bike.physics import Plant, load_params
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim import World, WorldConfig
    with pytest.raises(ConfigError, match=r"^substep_s: delay: a 0.1-ms substep is finer than its line") as e:
        World("lego", WorldConfig(substep_s=0.0001), effects=["battery", "delay:delay_s=0.02"])
    assert "\n" not in str(e.value)
    assert World("lego", WorldConfig(substep_s=0.0005), effects=["battery", "delay:delay_s=0.02"]).dt == 0.0005
    assert World("lego", WorldConfig(substep_s=0.0001), effects=["delay:delay_s=0.02"]).dt == 0.0001  # the world's own
    plant = Plant(load_params("lego"), [parse_effect("delay:delay_s=0.02")])
    plant.max_substep_s = 0.0001
    with pytest.raises(ValueError, match=r"^delay: a 0.1-ms substep is finer than its line holds \(40 substeps"):
        plant.step(plant.initial_state(), 0.3, 0.5, 0.01)
    plant.max_substep_s = 0.0005
    s, late = plant.initial_state(), []
    for k in range(8):                                 # 20 ms later: the duty acts from the 41st substep on
        s = plant.step(s, 0.3, 0.5, 0.005, t=0.005 * k)
        late.append(float(s[3]))
    assert late[3] == 0.0 and late[4] != 0.0


def test_a_logs_latencies_are_taken_in_turn(tmp_path):
    from ev3bike.onboard.log import COLUMNS
    from ev3bike.sim.backend import latencies_from_log
    path = tmp_path / "ride.csv"
    rows = ["# ev3bike-log/1", ",".join(COLUMNS)]
    for k, us in enumerate([-1, 2000, 6000, 3000]):
        values = dict((c, 0) for c in COLUMNS)
        values.update(tick=k, phase="run", steer_latency_us=us)
        rows.append(",".join(str(values[c]) for c in COLUMNS))
    path.write_text("\n".join(rows) + "\n")
    assert latencies_from_log(str(path)) == [0.002, 0.006, 0.003]       # ticks without a steer write skipped
    hw = from_args(parse(["--latency-log", str(path)]))
    hw.open(HARDWARE)
    got = []
    for k in range(1, 5):
        hw.sleep_until(0.01 * k)
        hw.set_steer_pct(10)
        got.append(round(hw.now() - 0.01 * k, 6))
    assert got == [0.002, 0.006, 0.003, 0.002]
    old = tmp_path / "old.csv"       # a log from before the column: every other column there
    before = [c for c in COLUMNS if c != "steer_latency_us"]
    old.write_text("# ev3bike-log/1\n" + ",".join(before) + "\n" + ",".join(
        "run" if c == "phase" else "0" for c in before) + "\n")
    with pytest.raises(ConfigError, match="no steer_latency_us column"):
        latencies_from_log(str(old))
    gz = tmp_path / "ride.csv.gz"    # what is not a log at all: one line, through the lab's reader
    gz.write_bytes(b"\x1f\x8b\x08\x00" + bytes(range(60)))
    with pytest.raises(ConfigError, match="--latency-log"):
        latencies_from_log(str(gz))


def test_a_stop_takes_no_latency_of_a_replayed_log(tmp_path):
    """A logged stop has no latency (-1): stopping the steer must not use up the next duty's."""
    from ev3bike.onboard.log import COLUMNS
    path = tmp_path / "ride.csv"
    rows = ["# ev3bike-log/1", ",".join(COLUMNS)]
    for k, us in enumerate([2000, -1, 6000, 3000]):          # tick 1: the steer was stopped
        values = dict((c, 0) for c in COLUMNS)
        values.update(tick=k, t_us=10000 * k, phase="run", steer_latency_us=us)
        rows.append(",".join(str(values[c]) for c in COLUMNS))
    path.write_text("\n".join(rows) + "\n")
    hw = from_args(parse(["--latency-log", str(path)]))
    hw.open(HARDWARE)
    got = []
    for k, stop in ((1, False), (2, True), (3, False), (4, False)):
        hw.sleep_until(0.01 * k)
        if stop:
            hw.stop_motor("steer", "coast")
            assert hw.now() == pytest.approx(0.01 * k)        # at once
        else:
            hw.set_steer_pct(10)
            got.append(round(hw.now() - 0.01 * k, 6))
    assert got == [0.002, 0.006, 0.003]


def parse(argv):
    return add_arguments(argparse.ArgumentParser()).parse_args(argv)


def test_command_line_options_build_the_simulated_bike(tmp_path):
    hw = from_args(parse(["--seed", "7", "--obstacle-m", "2.0", "--effect", "deadzone:width=0.1",
                          "--effect", "gyro_bias", "--world", "initial_lean_deg=1.5",
                          "--unplug", "ultrasonic@3"]))
    assert hw.seed == 7 and hw.config.obstacle_m == 2.0
    assert [e.name for e in hw.effects] == ["deadzone", "gyro_bias"]
    assert hw.effects[0].width == 0.1
    assert hw.config.initial_lean_deg == 1.5 and hw.unplug == {"ultrasonic": 3.0}
    assert math.degrees(hw.world.truth().lean_rad) == pytest.approx(1.5)
    default = from_args(parse([]))
    assert default.seed == 0 and default.config.obstacle_m == 3.0 and default.effects == ()
    assert from_args(parse(["--obstacle-m", "none"])).config.obstacle_m is None
    offsets = from_args(parse(["--world", "gyro_offsets_dps=0.3"]))
    assert offsets.config.gyro_offsets_dps == (0.3,)
    assert from_args(parse(["--world", "gyro_offsets_dps=[0.3, -0.2]"])).config.gyro_offsets_dps == (0.3, -0.2)


def test_a_lab_model_file_gives_parameters_and_effects(tmp_path):
    model = tmp_path / "m.yaml"
    model.write_text("format: ev3bike-model/1\nparams: lego\neffects:\n  - {name: backlash, width_rad: 0.03}\n")
    hw = from_args(parse(["--model", str(model), "--effect", "gain:gain=0.8"]))
    assert [e.name for e in hw.effects] == ["backlash", "gain"]
    assert hw.params.name == "lego"
    with pytest.raises(UserError, match="--params or --model"):
        from_args(parse(["--model", str(model), "--params", "lego"]))


def test_bad_options_are_refused_with_a_message_naming_them():
    with pytest.raises(ConfigError, match="obstacle"):
        parse_obstacle("far")
    with pytest.raises(ConfigError, match="obstacle"):
        parse_obstacle("-1")
    with pytest.raises(ConfigError, match="no_such_setting"):
        from_args(parse(["--world", "no_such_setting=1"]))
    with pytest.raises(ConfigError, match="--world"):
        from_args(parse(["--world", "initial_lean_deg"]))
    with pytest.raises(ConfigError, match="--world kick_lag_s"):
        from_args(parse(["--world", "kick_lag_s=fast"]))
    with pytest.raises(ConfigError, match="--world kick_lag_s"):
        from_args(parse(["--world", "kick_lag_s=null"]))
    assert from_args(parse(["--world", "steer_stop_deg=null"])).config.steer_stop_deg is None
    with pytest.raises(ConfigError, match="--obstacle-m"):
        from_args(parse(["--world", "obstacle_m=1"]))
    with pytest.raises(ConfigError, match="unplug"):
        from_args(parse(["--unplug", "gyro"]))
    with pytest.raises(ConfigError, match="effect"):
        from_args(parse(["--effect", "no_such_effect"]))
    with pytest.raises(ConfigError, match="motor"):
        from_args(parse(["--params", "benchmark"]))     # Meijaard's bicycle: no steer motor


def test_redact_argv_hides_what_the_lab_must_find():
    argv = ["--once", "--seed", "3", "--effect", "deadzone:width=0.1", "--model=m.yaml",
            "--world", "initial_lean_deg=1", "--gains", "g.yaml"]
    assert redact_argv(argv) == ["--once", "--seed", "3", "--effect", "...", "--model=...",
                                 "--world", "...", "--gains", "g.yaml"]


def _reads_of(hw, calls):
    """gyro_steer() at each tick of 3 s (the stand, the drive starting, a steer duty each tick)."""
    hw.set_kick_pct(-20)
    out = []
    for k in range(1, 301):
        if k == 100:
            hw.set_drive_pct(90)
        hw.sleep_until(0.01 * k)
        out.append(calls(hw))
        hw.set_steer_pct((k * 7) % 41 - 20)
    return out


@pytest.mark.parametrize("kwargs", [{}, {"effects": ("gyro_bias:rate_dps_per_s=0.3",)}, {"effects": ("gain:gain=0.6",)},
                                    {"unplug": {"drive": 100.0}}, {"access_cost_s": 0.0003}])
def test_gyro_steer_reads_what_gyro_dps_and_steer_deg_read(kwargs):
    """The tick's first two reads in one call (FakeHardware.gyro_steer -> World.gyro_steer, one measure of
    the fork): the same ints as the two reads, with and without a gyro effect, an unplug or access costs."""
    both = _reads_of(opened(seed=4, **kwargs), lambda hw: hw.gyro_steer())
    apart = _reads_of(opened(seed=4, **kwargs), lambda hw: (hw.gyro_dps(), hw.steer_deg()))
    assert both == apart and len(set(both)) > 10


def test_gyro_steer_takes_one_read_of_the_world_only_where_nothing_else_must_run(monkeypatch):
    """Where no access costs time, no device is unplugged, one gyro is read and neither read is replaced
    on the instance, gyro_steer asks the world once (its gyro_dps and steer_deg not called); else the two
    reads, each through its own method (a recorder that wraps hw.steer_deg sees every read)."""
    from ev3bike.sim.world import World

    def refused(*args):
        raise AssertionError("the world's single reads called")

    hw = opened(seed=4)
    with monkeypatch.context() as m:
        m.setattr(World, "gyro_dps", refused)
        m.setattr(World, "steer_deg", refused)
        hw.sleep_until(0.05)
        hw.gyro_steer()
    for kwargs in ({"unplug": {"gyro": 1.0}}, {"access_cost_s": 0.0003}):
        hw = opened(seed=4, **kwargs)
        with monkeypatch.context() as m:
            m.setattr(World, "gyro_dps", refused)
            with pytest.raises(AssertionError, match="single reads"):
                hw.gyro_steer()
    hw = opened(seed=4)
    seen = []
    read = hw.steer_deg
    hw.steer_deg = lambda: seen.append(1) or read()
    hw.gyro_steer()
    assert seen == [1]
    with pytest.raises(DeviceLost):
        opened(seed=4, unplug={"gyro": 0.0}).gyro_steer()
