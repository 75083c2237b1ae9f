"""The simulated bike (ev3bike.sim.World) behaves as the thesis's bike would, in device units."""
import dataclasses
import math

import numpy as np
import pytest

from ev3bike.physics import load_params
from ev3bike.sim import World, WorldConfig
from ev3bike.errors import ConfigError

TICK = 0.01


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


def ride_ticks(world, seconds, every=1):
    """Advance tick by tick, returning the readings of every ``every``-th tick."""
    out = []
    n0 = int(round(world.t / TICK))
    for k in range(1, int(round(seconds / TICK)) + 1):
        world.advance_to((n0 + k) * TICK)
        if k % every == 0:
            out.append(world.read())
    return out


def test_without_control_and_kickstand_up_the_bike_falls_within_two_seconds(lego):
    world = World(lego, seed=4)
    world.set_duties(kick_pct=40)             # up and clear of the ground in ~0.1 s, no steer control
    t_fall = None
    while world.t < 3.0 and t_fall is None:
        world.advance(TICK)
        if world.truth().fallen:
            t_fall = world.t
    assert t_fall is not None and t_fall < 2.0
    truth = world.truth()
    assert abs(truth.lean_rad) == pytest.approx(math.radians(world.config.ground_lean_deg))
    # Lying on the ground: lean clamped, the gyro reads (almost) nothing from now on.
    readings = ride_ticks(world, 1.0)
    assert world.truth().lean_rad == truth.lean_rad
    assert max(abs(r.gyro_dps[0]) for r in readings) <= 2


def test_riding_at_speed_with_the_kickstand_up_it_falls_too(lego):
    world = World(lego, WorldConfig(initial_lean_deg=0.5), seed=1)
    world.set_duties(drive_pct=90, kick_pct=40)
    world.advance(2.0)
    assert world.truth().fallen


def test_on_the_kickstand_it_stays_near_upright_standing_and_riding(lego):
    world = World(lego, seed=2)
    world.set_duties(kick_pct=-20)            # the thesis's calibration: press it down
    readings = ride_ticks(world, 3.0)
    assert world.truth().kick_support == 1.0
    kick = [r.kick_deg for r in readings]
    assert kick[-1] == kick[-30] < 0          # stalled on the ground: the encoder stops
    world.set_duties(drive_pct=90)
    peak = 0.0
    while world.t < 6.0:
        world.advance(TICK)
        peak = max(peak, abs(world.truth().lean_rad))
    assert not world.truth().fallen
    assert math.degrees(peak) < 2.0


def test_the_drive_reaches_the_table_speed_and_the_encoder_counts_the_wheel(lego):
    world = World(lego, seed=0)
    world.set_duties(drive_pct=90, kick_pct=-20)
    world.advance_to(3.0)                     # 10 lag time constants (lag_s = 0.3 in lego.yaml)
    truth = world.truth()
    assert truth.speed_mps == pytest.approx(0.525, rel=1e-3)      # thesis table: 90 % -> 0.525 m/s
    expected_deg = math.degrees(truth.travelled_m / 0.041)        # lego.yaml drive.wheel_radius
    assert abs(world.drive_deg() - expected_deg) <= 0.5
    assert isinstance(world.drive_deg(), int)


def test_encoders_read_whole_degrees_of_the_true_angles(lego):
    world = World(lego, WorldConfig(initial_steer_deg=10.0), seed=3)
    assert world.steer_deg() == 0             # the encoder counts from power-up, not from straight ahead
    world.set_duties(steer_pct=20, kick_pct=-20)
    for _ in range(50):
        world.advance(TICK)
        steer = world.steer_deg()
        true_deg = math.degrees(world.truth().steer_rad) - 10.0
        assert isinstance(steer, int)
        assert abs(steer - true_deg) <= 0.5 + 1e-9
    assert abs(world.steer_deg()) > 10       # it did move


def test_a_fork_turned_since_power_up_reads_as_turned_and_the_zero_stays_put(lego):
    """``steer_turned_deg``: the encoder reads the turn from the first read on (its zero is the
    power-up angle, a number: it was once a view into the initial state array, which the turn
    and the first substeps with an effect wrote into, moving the zero with the fork)."""
    for effects in ((), ("gain:gain=0.9",)):
        world = World(lego, WorldConfig(steer_turned_deg=12.0), effects=effects, seed=3)
        assert world.steer_deg() == 12
        zero = world.encoder_zero_rad
        world.set_duties(steer_pct=60, kick_pct=-20)
        world.advance(TICK)
        assert world.encoder_zero_rad == zero == 0.0
        true_deg = math.degrees(world.truth().steer_rad)
        assert abs(true_deg - 12.0) > 0.05 and abs(world.steer_deg() - true_deg) <= 0.5 + 1e-9


@pytest.mark.parametrize("effects", [(), ("delay:delay_s=0.02", "gyro_bias")], ids=["no effects", "effects"])
def test_a_state_array_handed_out_is_not_changed_by_later_substeps(lego, effects):
    """``World.state`` is a new array after each advance (the plain-float substeps step an array of
    the world's own): one read before, or the one given at the start, keeps its numbers."""
    world = World(lego, effects=effects, seed=2)
    first = world.state
    kept = first.copy()
    world.set_duties(steer_pct=40, kick_pct=-20)
    seen = []
    for k in range(1, 6):
        world.advance_to(k * TICK)
        seen.append((world.state, world.state.copy()))
        assert world.state is seen[-1][0]                      # the same array until the next advance
    assert np.array_equal(first, kept)
    assert all(np.array_equal(a, b) for a, b in seen)
    assert len({id(a) for a, _ in seen}) == len(seen) and not np.array_equal(seen[0][1], seen[-1][1])


def test_gyro_readings_are_whole_degrees_per_second(lego):
    world = World(lego, seed=5)
    world.set_duties(kick_pct=-20)
    values = [r.gyro_dps[0] for r in ride_ticks(world, 2.0)]
    assert all(isinstance(v, int) for v in values)
    assert set(values) <= {-2, -1, 0, 1, 2}   # still bike: noise of std 0.4 deg/s, quantised
    assert len(set(values)) >= 2


def test_gyro_noise_has_the_thesis_variance(lego):
    """White noise of variance 1.5e-6 / 0.03 = 5e-5 (rad/s)^2 (appendix-a.m: varGyro = WN_power / WN_Ts).

    Seen through the real reading path: the still bike (torque noise off, offset
    0) reads integer deg/s, so the readings' variance must be that of a Gaussian
    of std sqrt(5e-5) rad/s = 0.405 deg/s rounded to whole degrees per second,
    sum_k k^2 P(k). 2000 ticks estimate it to ~5 %; half the thesis's variance
    would read 60 % lower. The noise is redrawn every 10 ms tick: lag-1
    autocorrelation near 0.
    """
    from scipy.stats import norm

    world = World(lego, WorldConfig(torque_noise_power=(0.0, 0.0), gyro_offsets_dps=(0.0,)), seed=11)
    world.set_duties(kick_pct=-20)
    x = np.array([r.gyro_dps[0] for r in ride_ticks(world, 20.0)], float)
    sigma = math.degrees(math.sqrt(1.5e-6 / 0.03))
    k = np.arange(1, 6)
    expected = 2 * np.sum(k ** 2 * (norm.cdf((k + 0.5) / sigma) - norm.cdf((k - 0.5) / sigma)))
    assert x.var() == pytest.approx(expected, rel=0.15)
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.08


def test_the_obstacle_comes_closer_as_the_bike_travels(lego):
    world = World(lego, WorldConfig(obstacle_m=1.2), seed=0)
    assert world.dist_mm() == 1200
    world.set_duties(drive_pct=90, kick_pct=-20)
    last = 1200
    for _ in range(20):
        world.advance(0.1)
        dist = world.dist_mm()
        assert dist <= last
        last = dist
        assert abs(dist - 1000 * (1.2 - world.truth().travelled_m)) <= 0.5 + 1e-9   # 1 mm resolution
    assert last < 1200 - 700
    world.set_duties(drive_pct=100)
    world.advance(1.5)                        # it drives into the obstacle: a wall, it stops there
    assert world.dist_mm() == 0 and world.truth().against_obstacle
    assert world.truth().travelled_m == 1.2 and world.truth().speed_mps == 0.0
    far = World(lego, WorldConfig(obstacle_m=3.0), seed=0)
    assert far.dist_mm() == 2550              # beyond the sensor's 255 cm: nothing in range
    none = World(lego, WorldConfig(obstacle_m=None), seed=0)
    none.set_duties(drive_pct=100)
    none.advance(2.0)
    assert none.dist_mm() == 2550


def test_battery_reads_microvolts_and_sags_with_load(lego):
    world = World(lego, seed=0)
    idle = world.battery_uv()
    assert isinstance(idle, int) and 7.5e6 < idle < 8.0e6
    world.set_duties(drive_pct=90)
    world.advance(1.0)
    assert world.battery_uv() < idle - 100000


def test_same_seed_same_ride_other_seed_other_ride(lego):
    def run(seed):
        world = World(lego, seed=seed)
        world.set_duties(kick_pct=-20, drive_pct=80, steer_pct=5)
        return ride_ticks(world, 1.5)

    assert run(9) == run(9)
    assert run(9) != run(10)


def test_readings_do_not_depend_on_how_often_the_world_is_read(lego):
    a, b = World(lego, seed=6), World(lego, seed=6)
    for w in (a, b):
        w.set_duties(kick_pct=-20, drive_pct=90)
    dense = ride_ticks(a, 2.0, every=1)
    sparse = ride_ticks(b, 2.0, every=10)
    assert sparse == dense[9::10]


def test_two_gyros_have_their_own_noise_and_offsets(lego):
    world = World(lego, WorldConfig(gyro_offsets_dps=(0.0, 3.0)), seed=8, n_gyros=2)
    world.set_duties(kick_pct=-20)
    pairs = np.array([r.gyro_dps for r in ride_ticks(world, 2.0)])
    assert pairs.shape == (200, 2)
    assert pairs[:, 1].mean() - pairs[:, 0].mean() == pytest.approx(3.0, abs=0.3)


def test_effects_reach_the_plant(lego):
    """A steer gain effect halves the steer motor's torque: the (linear) steer moves half as far.

    Tyre scrub and torque noise off, so the standing bike's steer is linear in the duty.
    """
    quiet = WorldConfig(scrub_torque_nm=0.0, torque_noise_power=(0.0, 0.0))

    def steer_after(effects):
        world = World(lego, quiet, seed=1, effects=effects)
        world.set_duties(kick_pct=-20, steer_pct=15)
        world.advance(0.3)
        return world.truth().steer_rad

    nominal = steer_after(())
    halved = steer_after(["gain:gain=0.5"])
    assert nominal > 0.05
    assert halved / nominal == pytest.approx(0.5, rel=0.02)


def test_bad_settings_are_refused_by_name(lego):
    with pytest.raises(ConfigError, match="ground_lean_deg"):
        World(lego, WorldConfig(ground_lean_deg=-1))
    with pytest.raises(ConfigError, match="no_such"):
        WorldConfig().with_(no_such=1)
    world = World(lego)
    with pytest.raises(ValueError, match="drive_pct"):
        world.set_duties(drive_pct=101)


def test_torque_disturbances_have_the_thesis_variance(lego):
    """Steer torque noise: power 1e-7 N^2 m^2 s held 10 ms -> variance 1e-5 N^2 m^2 (appendix-a.m
    ``varTdelta = pr_delta / Ts``). Scrub and end stop off, so the world's steer torque is the noise
    alone; recorded at the plant's input (the real plant still steps: a world without effects
    steps it in plain floats, ``Plant.step_floats``)."""
    world = World(lego, WorldConfig(scrub_torque_nm=0.0, steer_stop_deg=None), seed=12)
    world.set_duties(kick_pct=-20)
    seen = []
    step = world.plant.step_floats

    def recording_step(x, u, speed, dt, torque_theta=0.0, torque_delta=0.0, *rest):
        x = step(x, u, speed, dt, torque_theta, torque_delta, *rest)
        seen.extend([torque_delta] * world.plant.steps_done)     # each substep's (a run's held over it)
        return x

    world.plant.step_floats = recording_step
    world.advance_to(10.0)
    # every 2-ms substep went through the plant until the unscrubbed steer dragged the bike over (~2.7 s)
    assert world.truth().fallen and len(seen) >= 1000
    held = np.array(seen[::5])                # one sample per 10 ms, held for 5 substeps of 2 ms
    assert np.all(np.array(seen[:5]) == seen[0])
    assert held.var() == pytest.approx(1e-5, rel=0.15)


@pytest.mark.parametrize("effects", [(), ("deadzone:width=0.08", "delay:delay_s=0.02", "coulomb:torque_nm=0.006")],
                         ids=["no effects", "three effects"])
def test_the_plain_float_world_rides_as_the_numpy_one(lego, effects):
    """A rigid-steer world steps the plant in plain floats (``Plant.step_floats``, the effects'
    hooks on its state array); made to take numpy's ``Plant.step`` for every substep, the same
    world must give the same bike: kickstand down, drive, a steer sweep, kickstand up, a fall."""
    a = World(lego, seed=7, effects=effects)
    b = World(lego, seed=7, effects=effects)
    assert a._floats
    b._floats = False
    worst, fell = 0.0, False
    for k in range(1, 701):
        for w in (a, b):
            if k == 1:
                w.set_duties(kick_pct=-20)
            if k == 200:
                w.set_duties(drive_pct=90, kick_pct=40)
            if k > 200:
                w.set_duties(steer_pct=int(round(25 * math.sin(k / 9.0))))
            w.advance_to(k * TICK)
        leans = a.lean_rad, b.lean_rad          # first, before truth() brings the state array up to date
        ta, tb = a.truth(), b.truth()
        assert leans == (ta.lean_rad, tb.lean_rad)      # the floats' path and numpy's
        worst = max(worst, max(abs(p - q) for p, q in zip(ta[1:6], tb[1:6])))
        assert a.read() == b.read(), k
        np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-12)   # the effects' states too
        fell = fell or ta.fallen
    assert worst < 1e-12
    assert fell and ta.kick_support == 0.0 and ta.travelled_m > 0.1      # every path of the loop ran


def test_the_maps_of_a_speed_ramp_are_computed_ahead_only_under_a_held_drive_duty(lego, monkeypatch):
    """Under a held duty the world asks the plant for a ramp's maps 256 at a time; under a duty that
    changes every tick (the runtime's soft stop) it does not (each block would serve 5 substeps), so
    a sweep's rides keep their maps instead of overflowing the shared store."""
    from ev3bike.physics import plant as plant_module
    monkeypatch.setattr(plant_module, "shared_rows", {})
    world = World(lego, WorldConfig(obstacle_m=None), seed=5)
    asked = []
    prefetch = world.plant.prefetch_maps
    monkeypatch.setattr(world.plant, "prefetch_maps", lambda speeds, dt: (asked.append(len(speeds)), prefetch(speeds, dt)))
    world.set_duties(drive_pct=90)
    k = 0
    while k < 300:
        k += 1
        world.advance_to(k * TICK)
    assert asked and set(asked) == {256}
    held = len(asked)
    for duty in range(89, 39, -1):                    # a new duty every tick
        world.set_duties(drive_pct=duty)
        k += 1
        world.advance_to(k * TICK)
    assert len(asked) == held


def test_a_later_ride_on_1_ms_substeps_finds_its_ramps_maps(lego, monkeypatch):
    """1-ms substeps (a delay's until session 9) meet ~11 000 speeds on the drive's ramp: the shared store keeps them all
    (with 8192 kept it overflowed in every such ride, and each later ride computed them again)."""
    from ev3bike.physics import plant as plant_module
    monkeypatch.setattr(plant_module, "shared_rows", {})
    computed = []
    for ride in range(2):
        world = World(lego, WorldConfig(obstacle_m=None, substep_s=0.001), effects=["delay:delay_s=0.02"], seed=5)
        assert world.dt == 0.001
        scalar, prefetch = world.plant._scalar_map, world.plant.prefetch_maps
        counts = [0, 0]
        monkeypatch.setattr(world.plant, "_scalar_map", lambda *a: (counts.__setitem__(0, counts[0] + 1), scalar(*a))[1])
        monkeypatch.setattr(world.plant, "prefetch_maps",
                            lambda speeds, dt: (counts.__setitem__(1, counts[1] + 1), prefetch(speeds, dt))[1])
        world.set_duties(drive_pct=90, kick_pct=-20)     # on the kickstand: it rolls upright, no rider needed
        for k in range(1, 1301):                     # 13 s: the ramp's speeds stop changing after ~11 s
            world.advance_to(k * TICK)
        computed.append(counts)
    assert computed[0][1] * 256 > 8192               # the first ride computed its ramp, 256 maps at a time
    assert computed[1] == [0, 0]                     # the second found every one


def _play_ramp_ride(lego, monkeypatch, blocks, kick_pct, ticks, spied, counted):
    """A world with backlash 0.05 on the drive's ramp (90 %), the stand at ``kick_pct``, the steer reversing
    through the play every 0.2 s, for ``ticks`` ticks: its states each tick, how many of the play's ``spied``
    calls ``counted`` (of the call's arguments) counts, and the world; without ``blocks`` it asks for no ramp maps."""
    world = World(lego, WorldConfig(obstacle_m=None), effects=["backlash:width_rad=0.05"], seed=6)
    play = world.plant.play_floats()
    calls = [0]
    method = getattr(play, spied)
    monkeypatch.setattr(play, spied, lambda *a: (calls.__setitem__(0, calls[0] + counted(a)), method(*a))[1])
    if not blocks:
        monkeypatch.setattr(world.plant, "prefetch_maps", lambda speeds, dt: None)
    world.set_duties(drive_pct=90, kick_pct=kick_pct)
    states = []
    for k in range(1, ticks + 1):
        if k % 20 == 1:
            world.set_duties(steer_pct=15 if k % 40 == 1 else -15)
        world.advance_to(k * TICK)
        states.append(list(world._x))
    return np.array(states), calls[0], world


def test_a_play_ramp_takes_its_blocks_maps_and_rides_as_the_piecewise_rk4_to_rounding(lego, monkeypatch):
    """With steer play the world asks for a ramp's maps ahead too (PlayFloats.prefetch_maps: the contact
    modes' maps of 256 speeds at once): its first-met speeds take them where each took the piecewise RK4
    (PlayFloats.rk4_substep), which is left to the substeps across the play's edges. The bike is the one
    without the blocks to rounding (over 6 s on the kickstand rolling up to speed, the steer reversing
    through the play every 0.2 s: within 1e-10 of each state's range), and a later world of the process,
    which finds the maps in the process's store, is the first one float for float."""
    from ev3bike.physics import playfloats
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})

    def ride(blocks):       # on the kickstand: it rolls upright, no rider needed
        states, calls, world = _play_ramp_ride(lego, monkeypatch, blocks, -20, 600, "rk4_substep", lambda a: 1)
        return states, calls, world.drive.speed_mps

    first, first_calls, speed = ride(True)
    later, later_calls, _ = ride(True)
    without, without_calls, _ = ride(False)
    assert speed > 0.4 and np.max(np.abs(first[:, 4] - first[:, 1])) > 0.025    # on the ramp, the play crossed
    assert np.array_equal(first, later) and first_calls == later_calls
    assert first_calls < 0.3 * without_calls         # the ramp's speeds took the blocks' maps
    scale = np.max(np.abs(without), axis=0)
    difference = np.max(np.abs(first - without), axis=0) / scale
    assert np.all(difference <= 1e-10) and np.any(difference > 0.0)     # measured 2e-12


def test_a_play_ramp_in_runs_takes_its_composed_maps_and_rides_as_the_piecewise_rk4_to_rounding(lego, monkeypatch):
    """With the stand up the world hands the plant a drive ramp's ticks as runs at a speed each substep, and with
    steer play a run whose speeds the blocks hold is one segment composed from their maps (PlayFloats.run's
    planned ramp runs, playfloats.ramp_segment_maps): the bike (open loop, the steer reversing through the play
    every 0.2 s, until it falls) is the one without the blocks, whose ramp takes the piecewise RK4 one by one, to
    rounding (within 1e-10 of each state's range, measured 9e-14; the same fall), and a later world of the
    process, which finds the composed runs in the process's store, is the first float for float."""
    from ev3bike.physics import playfloats
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    monkeypatch.setattr(playfloats, "shared_ramp_segments", {})

    def ride(blocks):       # the stand up: nothing holds the bike; the ramp runs' segments counted
        return _play_ramp_ride(lego, monkeypatch, blocks, 20, 150, "step_segment", lambda a: a[11] is not None)

    first, composed, world = ride(True)
    later, later_composed, _ = ride(True)
    without, none, alone = ride(False)
    assert world.kickstand.support == 0.0 and world.fallen and alone.fallen and world.drive.speed_mps > 0.3
    assert np.max(np.abs(first[:, 4] - first[:, 1])) > 0.025                      # the play crossed
    assert composed > 30 and none == 0                   # the ramp's runs composed (measured 46), none without blocks
    assert np.array_equal(first, later) and later_composed == composed
    scale = np.max(np.abs(without), axis=0)
    difference = np.max(np.abs(first - without), axis=0) / scale
    assert np.all(difference <= 1e-10) and np.any(difference > 0.0)


def test_a_substep_cut_at_instants_between_grid_points_keeps_the_grid(lego):
    """advance_exactly_to stops between two substeps (a substep cut in two, or three), advance_to
    finishes it: the clock reads each instant, the grid goes on, and with the duties unchanged the
    cut steps ride as the whole ones to RK4's own error (far below the sensors' resolution)."""
    # no torque that depends on the state (held over each step, it would differ by the step's size):
    # no scrub, no end stop, the kickstand clear of the ground
    config = WorldConfig(obstacle_m=None, scrub_torque_nm=0.0, steer_stop_deg=None, kick_initial_deg=30.0)
    cut, whole = World(lego, config, seed=3), World(lego, config, seed=3)
    for w in (cut, whole):
        w.set_duties(steer_pct=30)
    for k in range(1, 51):
        base = (k - 1) * TICK
        for instant in (base + 0.0013, base + 0.0017, base + 0.0031):   # twice in one substep, then a later one
            cut.advance_exactly_to(instant)
            assert cut.t == pytest.approx(instant, abs=1e-12)
        cut.advance_exactly_to(base + 0.0017)                # passed: nothing happens
        assert cut.t == pytest.approx(base + 0.0031, abs=1e-12)
        cut.advance_exactly_to(base + 0.004)                 # on the grid
        assert cut.t == pytest.approx(base + 0.004, abs=1e-12) and cut._part == 0.0
        cut.advance_exactly_to(base + 0.0055)
        for w in (cut, whole):
            w.advance_to(k * TICK)
        assert cut.t == whole.t and cut._part == 0.0
    assert cut.truth().steer_rad != whole.truth().steer_rad            # cut steps: other floats
    np.testing.assert_allclose(cut.state, whole.state, rtol=1e-7, atol=1e-9)     # measured: 6.5e-9 relative
    assert cut.read() == whole.read()


@pytest.mark.parametrize("effects", [(), ("backlash:width_rad=0.05",)], ids=["rigid", "play"])
def test_runs_of_substeps_in_one_plant_call_ride_as_one_by_one(lego, effects):
    """At the drive's steady speed, with no stand, scrub or battery stepped substep by substep, the
    world hands the plant runs of substeps (Plant.step_floats' ``substeps``), ended where the fork
    reaches its end stop or the bike the ground: the same bike as numpy's Plant.step one substep
    at a time (as test_the_plain_float_world_rides_as_the_numpy_one), through a run into the end
    stop at full duty and on to the fall. With steer play the run takes two 1-ms substeps at once
    in the gap (PlayFloats.run: another integrator there, and the contact modes' maps round
    otherwise): the same bike to 1e-6 of each state (measured 3e-8 at the most), falling at the same tick."""
    config = WorldConfig(obstacle_m=None, kick_initial_deg=30.0)
    a, b = World(lego, config, effects=effects, seed=4), World(lego, config, effects=effects, seed=4)
    b._floats = False
    runs = []
    step_floats = a.plant.step_floats

    def spy(*args, **kwargs):
        out = step_floats(*args, **kwargs)
        runs.append((args[9] if len(args) > 9 else 1, a.plant.steps_done))    # (substeps asked, stepped)
        return out
    a.plant.step_floats = spy
    for w in (a, b):
        w.set_duties(drive_pct=90)
        w.drive.speed_mps = w.drive.speeds_ahead(90, w.dt, 20000)[-1]    # its lag's fixed point, at once
    stopped = False
    for k in range(1, 301):
        for w in (a, b):
            w.set_duties(steer_pct=100 if k < 40 else -100)
            w.advance_to(k * TICK)
        leans = a.lean_rad, b.lean_rad          # first, before .state brings the array up to date
        np.testing.assert_allclose(a.state, b.state, rtol=1e-6 if effects else 0, atol=1e-9 if effects else 1e-12)
        if not effects:
            assert a.read() == b.read(), k
        stopped = stopped or abs(a.truth().steer_rad) > math.radians(90)
        assert leans == (a.truth().lean_rad, b.truth().lean_rad)   # rigid or play, runs or not
        assert a.fallen == b.fallen, k
        if a.fallen:
            break
    n = round(0.01 / a.dt)
    assert (n, n) in runs and stopped and a.fallen and b.fallen      # runs of a tick's substeps, the stop, the fall
    assert any(done < asked for asked, done in runs)                 # a run ended early (the stop, the fall)


def _ride_writes(held, once, ticks, duties=None):
    """Ride two worlds tick by tick, the steer written each tick at a latency: ``held`` by write_steer_at,
    ``once`` stepped to the write and set there; every tick's truth and readings compared, and the
    world read between a write and the next tick on every seventh."""
    rng = np.random.default_rng(2)
    for k in range(1, ticks + 1):
        tick = (k - 1) * TICK
        for w in (held, once):
            w.advance_to(tick)
            if duties and k in duties:
                w.set_duties(**duties[k])
        assert held.truth() == once.truth() and held.read() == once.read(), k
        # the brick's 2 ms mostly (a delayed duty then comes due at a write's instant), now and then another
        latency = 0.002 if k % 5 else (0.004, 0.0, 0.003, 0.006)[k // 5 % 4]
        pct = int(rng.integers(-40, 41))
        held.write_steer_at(tick + latency, pct)
        once.advance_exactly_to(tick + latency)
        once.set_duties(steer_pct=pct)
        if k % 7 == 0:                             # a read before the next tick: the world at the write
            assert held.lean_rad == once.truth().lean_rad     # World.lean_rad brings it there too
            assert held.t == once.t and held.truth() == once.truth() and held.steer_pct == once.steer_pct == pct


@pytest.mark.parametrize("effects", [(), ("gain:gain=0.6",), ("coulomb:torque_nm=0.005",), ("battery:v_ref=8.0",),
                                     ("delay:delay_s=0.02",)], ids=["none", "gain", "coulomb", "battery", "delay"])
def test_a_steer_write_held_to_the_next_advance_rides_as_written_at_once(lego, effects):
    """write_steer_at (the fake backend's write at its latency): where the world holds the write to the
    next advance and takes the tick's substeps in one call, the bike is the one stepped to the write
    and set there, float for float: on the stand pressed down, through the drive's ramp, raised
    (the stand's support fading) and on to the fall; then at the drive's steady speed with the stand
    clear (the plant's runs of substeps) to the fall; latencies on the grid, off it and none."""
    config = WorldConfig(obstacle_m=None)
    held, once = World(lego, config, effects=effects, seed=6), World(lego, config, effects=effects, seed=6)
    _ride_writes(held, once, 600, {1: dict(kick_pct=-20), 100: dict(drive_pct=90), 400: dict(kick_pct=40),
                                   430: dict(kick_pct=0)})
    assert held.fallen and held.truth().kick_angle_deg > 15.0
    config = WorldConfig(obstacle_m=None, kick_initial_deg=30.0)
    held, once = World(lego, config, effects=effects, seed=6), World(lego, config, effects=effects, seed=6)
    for w in (held, once):
        w.set_duties(drive_pct=90)
        w.drive.speed_mps = w.drive.speeds_ahead(90, w.dt, 20000)[-1]    # its lag's fixed point, at once
    _ride_writes(held, once, 300)
    assert held.fallen


def test_the_scrubs_torque_of_a_held_speed_is_the_formula_to_the_bit(lego):
    """``World._scrub_of(speed)`` (the stand's runs: the fade and size worked out once) and
    ``_scrub_torque`` give ``-fade T_s tanh(rate / w_s)`` with ``fade = 1 - |V| / V_fade`` float for
    float (zeros' signs included), and nothing (None, 0.0) from the fade's speed on."""
    w = World(lego, WorldConfig(scrub_torque_nm=0.013, scrub_rate_rps=0.11, scrub_fade_mps=0.1), seed=1)
    rng = np.random.default_rng(7)
    for speed in [0.0, -0.0, 0.1, -0.1, 0.3] + rng.uniform(-0.12, 0.12, 30).tolist():
        w.drive.speed_mps = speed
        fade = 1.0 - abs(speed) / 0.1
        scrub = w._scrub_of(speed)
        assert (scrub is None) == (fade <= 0.0), speed
        for rate in [0.0, -0.0, 1e-300] + rng.normal(0.0, 0.3, 100).tolist():
            want = 0.0 if fade <= 0.0 else -fade * 0.013 * math.tanh(rate / 0.11)
            got = w._scrub_torque(rate)
            assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), (speed, rate)
            if scrub is not None:
                assert scrub(rate) == want and math.copysign(1.0, scrub(rate)) == math.copysign(1.0, want)


@pytest.mark.parametrize("effects, calls", [((), 1), (("gain:gain=0.6",), 2)])
def test_a_tick_with_a_held_write_steps_the_battery_in_one_call_without_an_effect(lego, effects, calls):
    """Without an effect (none to read the voltage between), the call's set-up steps the battery's
    substeps before the held write and after it in one call (BatteryPack.step's ``then``); with one, two
    calls as before (its voltage after the write for the loop's hooks). The numbers: the test above."""
    world = World(lego, WorldConfig(obstacle_m=None), effects=effects, seed=6)
    world.set_duties(kick_pct=-20, drive_pct=90)
    seen = []
    step = world.battery.step
    world.battery.step = lambda *args: seen.append(args) or step(*args)
    for k in range(1, 51):
        world.write_steer_at((k - 1) * TICK + 0.002, k % 9 - 4)
        seen.clear()
        world.advance_to(k * TICK)
        assert len(seen) == calls, k


def _stand_one_by_one(a, b, taken):
    """World ``b`` made to step its stand one substep at a time (its stand made to look as if it might
    move: stepped every substep, the same floats; its plant as if it took no torques of the state: no
    runs on the stand); ``{world: [taken(args) of each plant call]}`` for both."""
    b.kickstand.put_support = lambda duty_pct: None        # (not put: stepped each substep)
    b.plant.takes_torques = False
    calls = {a: [], b: []}
    for w in (a, b):
        step_floats = w.plant.step_floats

        def spy(*args, _w=w, _f=step_floats):
            calls[_w].append(taken(args))
            return _f(*args)
        w.plant.step_floats = spy
    return calls


@pytest.mark.parametrize("seed, effects", [(1, ()), (5, ()), (1, ("gain:gain=0.6",)), (2, ("coulomb:torque_nm=0.005",)),
                                           (3, ("coulomb:torque_nm=0.005", "deadzone:width=0.05")),
                                           (1, ("backlash:width_rad=0.05",)),
                                           (2, ("backlash:width_rad=0.05", "gain:gain=0.6"))])
def test_the_stand_at_rest_rides_in_runs_as_one_by_one(lego, seed, effects):
    """On the stand at rest (the calibration: the stand pressed down and staying put, the drive at
    rest; no effect, or a gain, a dead zone, Coulomb friction, steer play alone or with a gain:
    Plant.takes_torques) the world hands
    the plant runs with the stand's lean torque and the tyre scrub from each substep's state
    (Plant.step_floats' ``torques``): float for float the world that steps
    those substeps one at a time (its stand made to look as if it might move: stepped every substep,
    the same floats), truth and readings every tick, with steer writes held into the tick's run, the
    drive started and stopped again (its speed decaying: the pressed ramp's runs, then one by one in the
    scrub's region, until it rests)."""
    a, b = World(lego, seed=seed, effects=effects), World(lego, seed=seed, effects=effects)
    calls = _stand_one_by_one(a, b, lambda args: len(args) > 13 and args[13] is not None)
    rng = np.random.default_rng(seed)
    for w in (a, b):
        w.set_duties(kick_pct=-20)
    for k in range(1, 401):
        pct = int(rng.integers(-20, 21))
        for w in (a, b):
            if k == 250:
                w.set_duties(drive_pct=60)               # off the stand's rest, then back to it
            if k == 300:
                w.set_duties(drive_pct=0, steer_pct=0)
            if k < 300:
                w.write_steer_at((k - 1) * TICK + 0.002, pct)
            w.advance_to(k * TICK)                        # then the steer held, the drive slowing to rest
        assert a.truth() == b.truth() and a.read() == b.read(), k
    assert a.truth().kick_support == 1.0 and not a.fallen
    assert sum(calls[a]) > 100 and not any(calls[b])        # runs on the stand; none in the one-by-one world


@pytest.mark.parametrize("seed, effects", [(1, ()), (4, ("gain:gain=0.6",)), (2, ("coulomb:torque_nm=0.005",)),
                                           (1, ("backlash:width_rad=0.05",)),
                                           (5, ("backlash:width_rad=0.05", "gain:gain=0.6"))])
def test_the_stand_moving_rides_in_runs_as_one_by_one(lego, seed, effects):
    """With the stand moving (lowered at rest at power-up, lifted as the drive ramps up, lowered again
    as it slows, and stopped part-way, its support partial) the world hands the plant runs whose lean
    torque takes the stand's support of each substep (Kickstand.supports_ahead), the kickstand stepped
    after the run by the substeps the run took (limits end some: the end stop set close): float for
    float the world stepped one substep at a time, truth and readings every tick."""
    cfg = WorldConfig(obstacle_m=None, steer_stop_deg=3.0)
    a, b = (World(lego, cfg, seed=seed, effects=effects) for _ in range(2))
    moving, ended = [], []              # a's runs with the stand moving, and those the limits ended early
    calls = _stand_one_by_one(a, b, lambda args: len(args) > 13 and args[13] is not None)
    step_floats = a.plant.step_floats

    def spy(*args):
        moving.append(len(args) > 13 and args[13] is not None and a.kickstand.speed_dps != 0.0)
        x = step_floats(*args)
        ended.append(moving[-1] and a.plant.steps_done < args[9])
        return x
    a.plant.step_floats = spy
    rng = np.random.default_rng(seed)
    duties = {1: dict(kick_pct=-20), 40: dict(drive_pct=80), 60: dict(kick_pct=30), 64: dict(kick_pct=0),
              80: dict(kick_pct=-20), 120: dict(kick_pct=20), 123: dict(kick_pct=-20), 130: dict(drive_pct=40),
              170: dict(kick_pct=15), 180: dict(kick_pct=-20), 210: dict(drive_pct=0)}
    for k in range(1, 301):
        pct = int(rng.integers(-8, 9))
        for w in (a, b):
            if k in duties:
                w.set_duties(**duties[k])
            w.write_steer_at((k - 1) * TICK + 0.002, pct)
            w.advance_to(k * TICK)
        assert a.truth() == b.truth() and a.read() == b.read(), k
    assert not a.fallen and a.truth().kick_support == 1.0
    # (Coulomb's friction keeps this steer off the stop: no run of it ends early)
    assert sum(moving) > 15 and (any(ended) or "coulomb" in effects[0]) and not any(calls[b])


@pytest.mark.parametrize("seed, effects", [(1, ()), (4, ("gain:gain=0.6",)), (2, ("coulomb:torque_nm=0.005",)),
                                           (1, ("backlash:width_rad=0.05",)),
                                           (2, ("backlash:width_rad=0.05", "gain:gain=0.6"))])
def test_the_stand_pressed_on_the_ramp_rides_in_runs_as_one_by_one(lego, seed, effects):
    """With the stand pressed down and staying put while the drive's speed ramps (a ride's start before
    the stand lifts, its stop once the stand is down again) the world hands the plant runs with the
    stand's lean torque from each substep's state, each substep at its own speed (Plant.step_floats'
    ``speeds`` and ``torques``; no steer torque of the state: every speed of a run past the scrub's fade):
    float for float the world stepped one substep at a time (its stand made to look movable), truth and
    readings every tick, through the drive's start (the scrub's region one by one), its ramp, a soft stop
    (the duty down each tick) and the obstacle (the runs short of it, one by one against it)."""
    a, b = (World(lego, WorldConfig(obstacle_m=0.5), seed=seed, effects=effects) for _ in range(2))
    calls = _stand_one_by_one(a, b, lambda args: len(args) > 13 and args[12] is not None and args[13] is not None)
    rng = np.random.default_rng(seed)
    for w in (a, b):
        w.set_duties(kick_pct=-20)
    for k in range(1, 221):
        pct = int(rng.integers(-20, 21))
        for w in (a, b):
            if k == 40:
                w.set_duties(drive_pct=90)
            if 150 <= k <= 180:
                w.set_duties(drive_pct=90 - 3 * (k - 150))
            w.write_steer_at((k - 1) * TICK + 0.002, pct)
            w.advance_to(k * TICK)
        assert a.truth() == b.truth() and a.read() == b.read(), k
    assert a.truth().kick_support == 1.0 and a.against_obstacle and not a.fallen
    assert sum(calls[a]) > 80 and not any(calls[b])         # runs on the pressed ramp; none one by one


def test_small_stores_of_ramp_segments_and_battery_loads_give_the_same_rides(lego, monkeypatch):
    """The process's kept results emptied when full and made again when asked: the steer-play ramp's composed
    segments (playfloats.SHARED_RAMP_SEGMENTS_KEPT: the plan's store cleared, a planned run the store let go
    composed alone in PlayFloats.step_segment) and the battery's loads per duty triple (battery.LOADS_KEPT)
    give two worlds on the stand-up ramp, their steer switched every 0.2 s, the same floats as with roomy
    stores, every tick; the let-go runs are met (their composing counted), so the paths are taken."""
    from ev3bike.physics import playfloats
    from ev3bike.sim import battery

    composed_alone = [0]
    compose = playfloats.ramp_segment_maps

    def counted(maps, h, switch):
        composed_alone[0] += maps.shape[0] == 1
        return compose(maps, h, switch)

    monkeypatch.setattr(playfloats, "ramp_segment_maps", counted)

    def ride(segments_kept, loads_kept):
        monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
        monkeypatch.setattr(playfloats, "shared_ramp_segments", {})
        monkeypatch.setattr(playfloats, "SHARED_RAMP_SEGMENTS_KEPT", segments_kept)
        monkeypatch.setattr(battery, "LOADS_KEPT", loads_kept)
        worlds = [World(lego, WorldConfig(obstacle_m=None), effects=["backlash:width_rad=0.05"], seed=6)
                  for _ in range(2)]
        rows = [[] for _ in worlds]
        for k in range(1, 301):
            for j, w in enumerate(worlds):
                if k == 1:
                    w.set_duties(drive_pct=90 - 10 * j, kick_pct=20)
                if k % 20 == 1:
                    w.set_duties(steer_pct=15 if k % 40 == 1 else -15)
                w.advance_to(k * 0.01)
                rows[j].append(list(w._x) + [w.battery.voltage_v, w.battery.current_a])
        return rows

    roomy = ride(4096, 4096)
    assert composed_alone[0] == 0
    assert ride(70, 1) == roomy
    assert composed_alone[0] > 0
