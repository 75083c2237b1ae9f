"""The simulation plant against the exact zero-order-hold discretisation of thesis eq. 2.5."""
import numpy as np
import pytest
from scipy.linalg import expm

from ev3bike.physics import Plant, load_params, state_space
from ev3bike.physics.effectbase import Effect, ParamSpec


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


def zoh(ss, ts):
    n = ss.A.shape[0]
    big = expm(np.block([[ss.A, ss.B], [np.zeros((1, n + 1))]]) * ts)
    return big[:n, :n], big[:n, n]


def test_steps_like_the_exact_discretisation(lego):
    plant, ss = Plant(lego), state_space(lego, 0.531)
    Ad, Bd = zoh(ss, 0.01)
    s, x = plant.initial_state([0.01, 0.0, 0.0, 0.0]), np.array([0.01, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(1)
    for u in rng.uniform(-0.3, 0.3, 40):
        s, x = plant.step(s, u, 0.531, 0.01), Ad @ x + Bd * u
    assert np.max(np.abs(s[:4] - x)) <= 1e-7 * np.max(np.abs(x))


def test_batch_rows_are_independent_bikes(lego):
    plant = Plant(lego)
    batch = plant.initial_state([0.01, 0.0, 0.0, 0.0], batch=3)
    u, v = np.array([0.2, -0.1, 0.0]), np.array([0.531, 0.3, 0.45])
    batch = plant.step(batch, u, v, 0.01)
    for i in range(3):
        single = plant.step(plant.initial_state([0.01, 0.0, 0.0, 0.0]), u[i], v[i], 0.01)
        np.testing.assert_allclose(batch[i], single, rtol=1e-14, atol=1e-16)


def test_duty_saturates_at_full_scale(lego):
    plant = Plant(lego)
    s0 = plant.initial_state()
    np.testing.assert_allclose(plant.step(s0, 3.0, 0.5, 0.01), plant.step(s0, 1.0, 0.5, 0.01))


def test_gyro_reads_with_its_gain(lego):
    plant = Plant(lego)
    angle, rate = plant.measure(plant.initial_state([0.0, 0.02, 0.5, 0.0]))
    assert angle == 0.02 and rate == pytest.approx(0.985 * 0.5)


class _Play(Effect):
    name = "test_play"
    parameters = (ParamSpec("half_width", 0.0, 0.0, 0.2, "rad", "play"),
                  ParamSpec("stiffness", 200.0, 1.0, 1e5, "N m/rad", "contact stiffness"))
    max_substep_s = 2e-4

    def steer_play(self):
        return self.half_width, self.stiffness, 0.05


def test_a_stiff_joint_without_play_behaves_as_the_rigid_steer(lego):
    rigid, split = Plant(lego), Plant(lego, [_Play(half_width=0.0, stiffness=2000.0)])
    s, t = rigid.initial_state([0.01, 0, 0, 0]), split.initial_state([0.01, 0, 0, 0])
    for _ in range(20):
        s, t = rigid.step(s, 0.2, 0.531, 0.01), split.step(t, 0.2, 0.531, 0.01)
    np.testing.assert_allclose(t[:4], s[:4], rtol=2e-2, atol=1e-4)


def test_play_lets_the_motor_move_before_the_fork(lego):
    plant = Plant(lego, [_Play(half_width=np.radians(5), stiffness=200.0)])
    s = plant.step(plant.initial_state(), 0.3, 0.531, 0.005)
    motor_angle, _ = plant.steer_motor(s)
    assert motor_angle > 5e-4 and abs(s[1]) < 1e-9    # the fork has not been touched yet


@pytest.mark.parametrize("speed", [0.0, 0.3, 0.531, 1.5])
def test_the_substep_map_is_the_four_runge_kutta_stages(lego, speed):
    """The rigid plant steps ``x+ = M(V) [x, k u, T]`` (plant.rk4_map_coefficients), which must be
    exactly classical RK4 on thesis eq. 2.5 with the inputs held: the stages written out here from
    ``state_space`` (A, B, G), the numpy path and the plain-float path agree to rounding."""
    ss = state_space(lego, speed)
    plant = Plant(lego)
    h, u, torque = 0.002, 0.37, np.array([2e-3, -1e-3])

    def f(x):
        return ss.A @ x + ss.B[:, 0] * u + ss.G @ torque

    x = np.array([0.02, -0.05, 0.3, -1.2])
    for _ in range(50):                       # 0.1 s: errors would compound
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    s = plant.initial_state([0.02, -0.05, 0.3, -1.2])
    floats = [0.02, -0.05, 0.3, -1.2]
    for _ in range(50):
        s = plant.step(s, u, speed, h, torque=torque)
        floats = plant.step_floats(floats, u, speed, h, *torque)
    scale = np.max(np.abs(x))
    assert np.max(np.abs(s[:4] - x)) <= 1e-13 * scale
    assert np.max(np.abs(np.array(floats) - x)) <= 1e-13 * scale


@pytest.mark.parametrize("spec", ["deadzone:width=0.08", "saturation:limit=0.2", "gain:gain=0.7",
                                  "battery:v_ref=9.0", "delay:delay_s=0.013", "lag:tau_s=0.03",
                                  "coulomb:torque_nm=0.006", "gyro_bias:rate_dps_per_s=0.1",
                                  "gyro_scale:scale=1.1", "speed:v_mps=0.4"])
def test_step_floats_runs_each_effect_as_step_does(lego, spec):
    """Every library effect with a rigid steer: the plain-float step (hooks on the state array,
    mechanics in floats) and numpy's ``Plant.step`` give the same states, the effects' own
    included, over 200 ticks of random duties and torques at a changing speed."""
    from ev3bike.physics.effects import parse_effect
    plant = Plant(lego, [parse_effect(spec)])
    rng = np.random.default_rng(5)
    s = plant.initial_state([0.01, 0.0, 0.0, 0.0])
    f = np.array(s)
    x = f[:4].tolist()
    for k in range(200):
        u, v, torque = rng.uniform(-0.5, 0.5), 0.3 + 0.001 * k, rng.normal(0.0, 3e-3, 2)
        s = plant.step(s, u, v, 0.01, t=0.01 * k, battery_v=7.6, torque=torque)
        x = plant.step_floats(x, u, v, 0.01, torque[0], torque[1], t=0.01 * k, battery_v=7.6, s=f)
        f[:4] = x
    np.testing.assert_allclose(f, s, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(s[:4])) > 1e-3                     # it moved


def test_step_floats_is_for_the_bike_and_needs_the_effects_states(lego):
    from ev3bike.physics.effects import parse_effect
    with pytest.raises(ValueError, match="not the bench"):
        Plant(lego, bench_inertia=0.0).step_floats([0.0] * 4, 0.1, 0.5, 0.01)
    with pytest.raises(ValueError, match="state array"):
        Plant(lego, [parse_effect("gain:gain=0.8")]).step_floats([0.0] * 4, 0.1, 0.5, 0.01)


def _play_ride(plant, floats, substep_s, seconds=3.0, runs=False):
    """The six mechanical states after each tick of an open-loop ride with steer play: a duty
    re-drawn every 5 ticks (the motor crosses the play at each reversal), torque noise, 0.5 m/s;
    ``plant.step`` (numpy) or ``plant.step_floats`` over substeps of ``substep_s``; ``runs``: the
    tick's ten 1-ms substeps in one ``step_floats`` call (the world's runs of substeps, inputs held)."""
    plant.max_substep_s = substep_s
    rng = np.random.default_rng(5)
    s = plant.initial_state([0.01, 0.0, 0.0, 0.0])
    x, f = s[:6].tolist(), np.array(s)
    out = []
    for k in range(int(round(seconds / 0.01))):
        if k % 5 == 0:
            u = rng.uniform(-0.4, 0.4)
        torque = rng.normal(0.0, 3e-3, 2)
        if runs:
            x = plant.step_floats(x, u, 0.5, 0.001, torque[0], torque[1], t=0.01 * k, battery_v=7.6, s=f, substeps=10)
            assert plant.steps_done == 10
            out.append(list(x))
            continue
        for j in range(10):                           # the world's 1-ms steps
            t = 0.01 * k + 0.001 * j
            if floats:
                x = plant.step_floats(x, u, 0.5, 0.001, torque[0], torque[1], t=t, battery_v=7.6, s=f)
            else:
                s = plant.step(s, u, 0.5, 0.001, t=t, battery_v=7.6, torque=torque)
        out.append(list(x) if floats else s[:6].tolist())
    return np.array(out)


def _play_derivative(plant):
    """The two-body derivative (numpy's Plant.derivative) as the play tests read RK4's stages:
    ``f(*y, v, v * v, drive, t0, t1)``, six floats."""
    return lambda *a: plant.derivative(a[:6], a[6], a[8], a[9:]).tolist()


@pytest.mark.parametrize("specs", [["backlash:width_rad=0.05"], ["backlash:width_rad=0.2", "coulomb:torque_nm=0.005"]])
def test_step_floats_steps_the_play_as_step_does_to_far_below_the_integrators_error(lego, specs):
    """Steer play in plain floats (the simulated bike's path: a contact mode's RK4 map,
    PlayFloats.mode_substep, and the piecewise RK4 where a substep's stages cross the play's edge,
    PlayFloats.rk4_substep: ev3bike.physics.playfloats) against numpy's Plant.step (the lab's): the same RK4 of the same
    two-body derivative, rounded otherwise (numpy's 2x2 products fuse a multiply-add in OpenBLAS;
    the map's 54 products are another order of operations), so the two differ in the last bits;
    over 3 s of reversals through the play (a fall, open loop: errors grow with the bike) that
    difference stays at least 1e6 times below the integrator's own, the numpy ride at half the
    substep (0.5 ms) as the reference (measured: 4e-13 of each state's range, against 7e-4 and
    1.6e-2 for the integrator; the piecewise RK4 alone, until session 9, 5e-16 to 2e-15)."""
    from ev3bike.physics.effects import parse_effect

    plants = []

    def ride(floats, substep_s):
        plants.append(Plant(lego, [parse_effect(e) for e in specs]))
        return _play_ride(plants[-1], floats, substep_s)

    floats, numpy, reference = ride(True, 0.001), ride(False, 0.001), ride(False, 0.0005)
    scale = np.max(np.abs(numpy), axis=0)
    rounding = np.max(np.abs(floats - numpy), axis=0) / scale
    integrator = np.max(np.abs(numpy - reference), axis=0) / scale
    assert np.all(rounding <= 1e-11)
    assert np.all(rounding <= 1e-6 * integrator)
    maps = plants[0].play_floats().mode_maps[(0.5, 0.001)]
    assert all(m is not None for m in maps)           # the float ride took each mode's map
    assert np.any(floats != numpy)                    # the test does compare two paths
    motor, fork = floats[:, 4], floats[:, 1]
    assert np.max(np.abs(motor - fork)) > 0.5 * float(specs[0].split("=")[1]) / 2   # the play was crossed


@pytest.mark.parametrize("width", [0.05, 0.2])
def test_a_run_of_play_substeps_takes_two_at_once_in_the_gap_far_below_the_integrators_error(lego, width):
    """Plant.step_floats' runs of substeps with steer play and no hooks (the world's runs at a held
    speed) step two 1-ms substeps as one RK4 substep of 2 ms where all four of its stages stay in
    the gap (PlayFloats.run): there fork and shaft are two smooth linear systems (eigenvalues up to
    ~27 1/s, RK4's local error ~4e-9 of a step at 2 ms), where the contact's fast mode (~320 1/s)
    keeps the 1-ms substeps. Another integrator in the gap, so the ride differs from the 1-ms one
    beyond rounding; over the 3-s open-loop ride of reversals the difference from numpy's 1-ms ride
    stays below 1e-4 of that ride's own error against numpy at 0.5 ms (measured 2.7e-10 and 1.4e-8
    of each state's range, against 6.6e-4 and 8.4e-4: 4e-7 and 1.7e-5 of it)."""
    from ev3bike.physics.effects import parse_effect

    def plant():
        return Plant(lego, [parse_effect("backlash:width_rad=%g" % width)])

    paired = plant()
    runs = _play_ride(paired, True, 0.001, runs=True)
    numpy, reference = _play_ride(plant(), False, 0.001), _play_ride(plant(), False, 0.0005)
    scale = np.max(np.abs(numpy), axis=0)
    pairs = np.max(np.abs(runs - numpy), axis=0) / scale
    integrator = np.max(np.abs(numpy - reference), axis=0) / scale
    assert np.all(pairs <= 1e-4 * integrator)
    assert np.all(pairs > 1e-11)      # not the 1-ms substeps, whose maps round at ~4e-13: the pairs were taken
    assert list(paired.play_floats().segments) == [(0.5, 0.001)]    # the run took its segments
    assert np.max(np.abs(runs[:, 4] - runs[:, 1])) > width / 2   # the play was crossed


def test_a_contact_modes_map_is_the_piecewise_rk4_and_a_substep_across_an_edge_is_that_rk4_itself(lego):
    """PlayFloats.mode_substep against PlayFloats.rk4_substep (the RK4 of the two-body
    derivative, written out) on random states in the gap, pushed either way and near the edges:
    where the four stages stay in the state's mode, the map's substep is the same RK4 to a few ulps
    of the states' size; where they do not (a contact made or broken within the substep), it is
    that RK4, float for float; a speed met for the first time takes the RK4 too (no map yet)."""
    from ev3bike.physics.effects import parse_effect
    play = Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats()
    b = play.half_width
    rng = np.random.default_rng(3)
    y, args = (0.0, 0.01, 0.0, 0.1, 0.01 + 0.9 * b, 0.2), (0.41, 0.001, 0.01, 0.0, 0.0)
    assert play.mode_substep(y, *args) == play.rk4_substep(y, *args)   # first met
    assert not play.mode_maps
    mapped, across = {0: 0, 1: 0, 2: 0}, 0
    for _ in range(3000):
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        y[4] = y[1] + rng.uniform(-1.5 * b, 1.5 * b)
        y = tuple(y.tolist())
        v = float(rng.choice([0.0, 0.41]))
        args = (v, 0.001) + tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
        play.mode_substep(y, *args)                      # met once (the first time takes the RK4)
        got, rk4 = play.mode_substep(y, *args), play.rk4_substep(y, *args)
        gap = y[4] - y[1]
        mode = 1 if gap > b else 2 if gap < -b else 0
        maps = play.mode_maps[(v, 0.001)]
        assert maps[mode] is not None
        if _rk4_stage_modes(_play_derivative(play.plant), y, args, b) == {mode}:
            assert np.max(np.abs(np.subtract(got, rk4))) <= 16 * np.spacing(max(1.0, np.max(np.abs(rk4))))
            mapped[mode] += got != rk4
        else:
            assert got == rk4
            across += 1
    assert min(mapped.values()) > 100 and across > 50       # every mode's map taken, and edges crossed


def _rk4_stage_modes(f, y, args, b):
    """The contact modes (0 in the gap, 1 / 2 pushed either way) of RK4's four stage points from ``y``
    (``args``: speed, substep, drive, torques), as the derivative ``f`` (:func:`_play_derivative`) sees them."""
    v, h = args[0], args[1]
    k1 = f(*y, v, v * v, *args[2:])
    y2 = [a + 0.5 * h * d for a, d in zip(y, k1)]
    k2 = f(*y2, v, v * v, *args[2:])
    y3 = [a + 0.5 * h * d for a, d in zip(y, k2)]
    k3 = f(*y3, v, v * v, *args[2:])
    y4 = [a + h * d for a, d in zip(y, k3)]
    return set(1 if g > b else 2 if g < -b else 0 for g in (p[4] - p[1] for p in (y, y2, y3, y4)))


def test_a_ramps_speeds_take_their_blocks_maps_within_a_few_ulps_of_the_piecewise_rk4(lego, monkeypatch):
    """A speed of a drive's ramp (met once) that the world's block ahead holds (Plant.prefetch_maps with
    steer play: PlayFloats.prefetch_maps, the contact modes' maps as polynomials in the speed,
    playfloats.ramp_maps) takes its mode's map where a first-met speed took the piecewise RK4: on random
    states in the gap, pushed either way and near the edges, where the four stages stay in the mode
    the same RK4 to 16 ulps of the states' size (the contact modes' maps' own bound above), where they
    do not that RK4 float for float; a speed no block holds still takes the RK4. The maps are each
    speed's own whichever block computes them (so the process's store changes no number), and
    play_mode_map's to 1e-14 of each entry's size."""
    from ev3bike.physics import playfloats
    from ev3bike.physics.effects import parse_effect
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    plant = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    play = plant.play_floats()
    b, h = play.half_width, 0.001
    speeds = [0.2 + 1e-4 * i + 1e-9 * (i % 7) for i in range(3200)]
    rng = np.random.default_rng(11)
    mapped, across = {0: 0, 1: 0, 2: 0}, 0
    f = _play_derivative(plant)
    for start in range(0, len(speeds), 256):
        plant.prefetch_maps(speeds[start:start + 256], h)
        assert plant.has_map(speeds[start], h) and (start == 0 or not plant.has_map(speeds[0] - 1e-3, h))
        for v in speeds[start:start + 256]:
            y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
            y[4] = y[1] + rng.uniform(-1.5 * b, 1.5 * b)
            y = tuple(y.tolist())
            args = (v, h) + tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
            got, rk4 = play.mode_substep(y, *args), play.rk4_substep(y, *args)   # met for the first time
            gap = y[4] - y[1]
            mode = 1 if gap > b else 2 if gap < -b else 0
            if _rk4_stage_modes(f, y, args, b) == {mode}:
                assert np.max(np.abs(np.subtract(got, rk4))) <= 16 * np.spacing(max(1.0, np.max(np.abs(rk4))))
                mapped[mode] += got != rk4
            else:
                assert got == rk4
                across += 1
    assert min(mapped.values()) > 100 and across > 50       # every mode's block map taken, and edges crossed
    y, args = (0.0, 0.01, 0.0, 0.1, 0.01 + 0.5 * b, 0.2), (0.123, h, 0.01, 0.0, 0.0)
    assert play.mode_substep(y, *args) == play.rk4_substep(y, *args)     # a speed no block holds
    # each speed's own numbers: again from a fresh store, in other blocks, against play_mode_map
    last = speeds[len(speeds) // 256 * 256:]                 # the last block's (the plant holds its latest blocks)
    kept = dict((v, play.ramp_maps[v][2]) for v in last)
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    other = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    for start in (len(speeds) - len(last) - 3, len(speeds) - 50):
        other.prefetch_maps(speeds[start:start + 31], h)
        assert all(other.play_floats().ramp_maps[v][2] == kept[v] for v in speeds[start:start + 31] if v in kept)
    for v in last[::17]:
        ramp = np.frombuffer(kept[v])
        for side, part in ((0, ramp[:72]), (1, ramp[72:])):
            direct = np.array(playfloats.play_mode_map(*play.mode_system(v, side), h))
            assert np.all(np.abs(part - direct) <= 1e-14 * np.maximum(1.0, np.abs(direct)))


def test_a_ramps_runs_on_its_blocks_maps_are_composed_and_step_as_the_piecewise_rk4_to_a_few_ulps(lego, monkeypatch):
    """PlayFloats.run with a speed each substep (the world's runs on a drive's ramp) whose speeds all the
    plant's latest blocks hold (prefetch_maps) takes its substeps in one mode at once, composed from those
    speeds' maps (playfloats.ramp_segment_maps through PlayFloats.step_segment's ``speeds``), as at a held
    speed: on random states in the gap, pushed either way and near the edges, with the write inside the run
    and the end stop near, the same substeps stepped as the piecewise RK4 one by one at each substep's speed
    (PlayFloats.rk4_substep, the reference: where a stage leaves the mode the run takes it), within 128 ulps
    of the states' size (measured 42). The composed runs are kept in the process's store: a later plant steps them float
    for float. A run with a speed no block holds goes one by one as before, float for float."""
    from ev3bike.physics import playfloats
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim.drive import DriveMotor
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    monkeypatch.setattr(playfloats, "shared_ramp_segments", {})

    def plant():
        return Plant(lego, [parse_effect("backlash:width_rad=0.05")])

    first, later = plant(), plant()
    b, h = first.play_floats().half_width, 0.001
    drive = DriveMotor([60, 90], [0.355, 0.525], 0.041, 0.3)
    speeds = drive.speeds_ahead(90, h, 2560)
    for p in (first, later):
        p.prefetch_maps(speeds[:256], h)                 # the world's first block (a plant holds 1024 speeds)
    rng = np.random.default_rng(12)
    calls = {}
    play = first.play_floats()
    for name in ("mode_substep", "rk4_substep", "step_segment"):
        method = getattr(play, name)
        setattr(play, name, lambda *a, _m=method, _n=name: (calls.__setitem__(_n, calls.get(_n, 0) + 1), _m(*a))[1])
    reference = plant().play_floats()
    worst, outcomes = 0.0, set()
    for trial in range(600):
        start = 10 * (trial % 25)
        n = int(rng.integers(2, 11))
        ahead = speeds[start:start + n]
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        side = int(rng.choice([-1, 0, 1]))
        y[4] = y[1] + (side * (b + abs(rng.normal(0.0, 0.003))) if side else rng.uniform(-b, b))
        y = tuple(y.tolist())
        k = int(rng.integers(0, n))
        u, u_then, t0, t1 = rng.normal(0.0, [0.05, 0.05, 0.003, 0.003]).tolist()
        limits = (abs(y[1] + 0.004 * y[3]), 10.0) if rng.uniform() < 0.3 else None    # the steer's, ~4 ms on
        then = (k, u_then) if k else None
        got, done = play.run(y, ahead[0], h, n, u, t0, t1, limits, ahead, then)
        assert later.play_floats().run(y, ahead[0], h, n, u, t0, t1, limits, ahead, then) == (got, done)
        z = y
        for i, v in enumerate(ahead):
            z = reference.rk4_substep(z, v, h, u_then if then and i >= k else u, t0, t1)
            if limits is not None and abs(z[1]) > limits[0]:
                break
        assert done == i + 1, trial
        worst = max(worst, np.max(np.abs(np.subtract(got, z))) / np.spacing(max(1.0, np.max(np.abs(z)))))
        outcomes.add((side, done == n, limits is not None and done < n))
        # the same run from a plant whose blocks do not hold these speeds: one by one (mode_substep), as before
        unheld, other = plant(), plant()
        one = tuple(y)
        for i, v in enumerate(ahead[:done]):
            one = other.play_floats().mode_substep(one, v, h, u_then if then and i >= k else u, t0, t1)
        assert unheld.play_floats().run(y, ahead[0], h, n, u, t0, t1, limits, ahead, then) == (one, done)
    assert worst <= 128, worst                           # measured 42
    # every run from its first substep by its composed maps (the rest of one a crossing cut short one by one),
    # the substeps across an edge by the piecewise RK4
    assert calls["step_segment"] == 600 and calls["rk4_substep"] > 100
    assert calls["mode_substep"] < 0.3 * 600 * 6
    # a run composed with the others planned with it has the numbers it has composed alone
    (store,) = playfloats.shared_ramp_segments.values()
    assert len(store) > 100
    for (run, switch, contact), segment in list(store.items())[::37]:
        maps = np.array([np.frombuffer(play.ramp_maps[v][2])[72 * contact:72 * contact + 72] for v in run])
        assert np.array_equal(segment[0].__self__, playfloats.ramp_segment_maps(maps[None], h, switch)[0])
    assert {(s, whole) for s, whole, _ in outcomes} == {(s, w) for s in (-1, 0, 1) for w in (True, False)}
    assert any(limited for _, _, limited in outcomes)
    assert not unheld.play_floats().ramp_maps and not unheld.play_floats().segments


def test_a_new_substeps_blocks_forget_the_runs_planned_on_the_old_ones(lego, monkeypatch):
    """PlayFloats.prefetch_maps at a new substep starts its blocks afresh, and with them the order and the runs
    planned on the old substep's (PlayFloats._planned_ramp): a run at the new substep over speeds planned at the
    old one goes one by one on its own substep's maps, as on a plant that never had the old blocks, float for
    float (before, it looked up the old plan's composed segment and raised KeyError)."""
    from ev3bike.physics import playfloats
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim.drive import DriveMotor
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    monkeypatch.setattr(playfloats, "shared_ramp_segments", {})
    drive = DriveMotor([60, 90], [0.355, 0.525], 0.041, 0.3)
    old, new = drive.speeds_ahead(90, 0.001, 256), drive.speeds_ahead(60, 0.0005, 256)
    y = (0.01, 0.0, 0.0, 0.0, 0.0, 0.0)
    moved, fresh = (Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats() for _ in range(2))
    moved.prefetch_maps(old, 0.001)
    moved.run(y, old[0], 0.001, 5, 0.0, 0.0, 0.0, None, old[:5])          # planned on the old blocks
    moved.prefetch_maps(new, 0.0005)
    fresh.prefetch_maps(new, 0.0005)
    assert moved.run(y, old[0], 0.0005, 5, 0.0, 0.0, 0.0, None, old[:5]) == \
        fresh.run(y, old[0], 0.0005, 5, 0.0, 0.0, 0.0, None, old[:5])


def test_a_full_ramp_store_takes_a_partly_known_block_whole(lego, monkeypatch):
    """PlayFloats.prefetch_maps' process store (SHARED_RAMP_MAPS_KEPT speeds a bike) emptied when a block
    would overflow it: a block whose speeds are partly in the store before the clear gets every one of its
    speeds' maps after it (the reviewer's KeyError), the same bytes as a fresh store's."""
    from ev3bike.physics import playfloats
    from ev3bike.physics.effects import parse_effect
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    monkeypatch.setattr(playfloats, "SHARED_RAMP_MAPS_KEPT", 64)
    plant = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    play, h = plant.play_floats(), 0.001
    speeds = [0.3 + 1e-4 * i for i in range(96)]
    plant.prefetch_maps(speeds[:48], h)
    (store,) = playfloats.shared_ramp_maps.values()
    assert len(store) == 48
    plant.prefetch_maps(speeds[32:80], h)             # 16 known, 32 new: 80 > 64, the store is emptied
    assert sorted(store) == speeds[32:80] and all(play.ramp_maps[v] is store[v] for v in speeds[32:80])
    monkeypatch.setattr(playfloats, "shared_ramp_maps", {})
    other = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    other.prefetch_maps(speeds[32:80], h)
    assert all(other.play_floats().ramp_maps[v][2] == store[v][2] for v in speeds[32:80])


@pytest.mark.parametrize("specs", [["gain:gain=0.6"], ["deadzone:width=0.05", "battery"], ["saturation:limit=0.3", "gyro_bias"]])
def test_memoryless_duty_effects_run_once_a_call_and_step_as_one_by_one(lego, specs):
    """Where the only hooks are memoryless maps of the duty and the voltage (StaticDuty's), a call's
    substeps share one effective duty: Plant.step_floats runs the hooks once for a run of substeps,
    and the bike is, float for float, the one stepped a substep a call."""
    from ev3bike.physics.effects import parse_effect

    def plant():
        return Plant(lego, [parse_effect(e) for e in specs])

    run, single = plant(), plant()
    assert run.duty_once
    calls = []
    spied = [e for e in run.effects if e.name not in ("gyro_bias", "backlash")][-1]
    hook = spied.duty
    spied.duty = lambda *a: (calls.append(1), hook(*a))[1]     # bound when the plant first steps
    rng = np.random.default_rng(2)
    s_run, s_one = run.initial_state([0.01, 0.0, 0.0, 0.0]), single.initial_state([0.01, 0.0, 0.0, 0.0])
    x_run, x_one = s_run[:run.n_mech].tolist(), s_one[:single.n_mech].tolist()
    h = run.max_substep_s                                # the world's substep: 2 ms, with play 1 ms
    n = int(round(0.01 / h))
    for k in range(60):
        u, volts = rng.uniform(-0.5, 0.5), 7.4 + 0.01 * k
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        x_run = run.step_floats(x_run, u, 0.5, h, t0, t1, t=0.01 * k, battery_v=volts, s=s_run, substeps=n)
        for j in range(n):
            x_one = single.step_floats(x_one, u, 0.5, h, t0, t1, t=0.01 * k + h * j, battery_v=volts, s=s_one)
        assert x_run == x_one, k
    assert len(calls) == 60                              # once a call, not once a substep


@pytest.mark.parametrize("spec", ["gain:gain=0.7", "deadzone:width=0.05"])
def test_steer_play_with_a_memoryless_duty_effect_runs_as_play_alone_at_the_effective_duty(lego, spec):
    """Steer play and a memoryless duty map (a gain, a dead zone): a call's substeps share one
    effective duty (the hook runs once), and the run is then play's own run with the inputs held,
    2-ms gap pairs included (PlayFloats.run): float for float the play bike without the effect
    driven at the effect's duty, so adding a gain of 1.0 changes no number of a play ride (old9's
    final read: this path used to step 1-ms substeps one by one, another integrator)."""
    from ev3bike.physics.effects import parse_effect

    both = Plant(lego, [parse_effect("backlash:width_rad=0.05"), parse_effect(spec)])
    alone = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    effect = both.effects[1]
    assert both.duty_once
    rng = np.random.default_rng(4)
    s_both, s_alone = both.initial_state([0.01, 0.0, 0.0, 0.0]), alone.initial_state([0.01, 0.0, 0.0, 0.0])
    x_both, x_alone = s_both[:6].tolist(), s_alone[:6].tolist()
    h = both.max_substep_s
    n = int(round(0.01 / h))
    for k in range(120):
        u, volts = rng.uniform(-0.5, 0.5), 7.4 + 0.01 * k
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        x_both = both.step_floats(x_both, u, 0.5, h, t0, t1, t=0.01 * k, battery_v=volts, s=s_both, substeps=n)
        x_alone = alone.step_floats(x_alone, effect.static_float(u, volts), 0.5, h, t0, t1, t=0.01 * k,
                                    battery_v=volts, s=s_alone, substeps=n)
        assert x_both == x_alone, k
    assert list(both.play_floats().segments) == [(0.5, h)]    # the run took its segments' path


def test_only_a_memoryless_duty_is_run_once_a_call(lego):
    from ev3bike.physics.effects import DeadZone, parse_effect

    class Drifting(DeadZone):                            # a dead zone whose width grows with time: not memoryless
        def duty(self, u, states, ctx):
            return DeadZone.duty(self, u * (1.0 + ctx.t), states, ctx)

    for specs in (["coulomb:torque_nm=0.005"], ["delay:delay_s=0.02"], ["lag:tau_s=0.03", "gain:gain=0.8"]):
        assert not Plant(lego, [parse_effect(e) for e in specs]).duty_once, specs
    assert not Plant(lego, [Drifting(width=0.05)]).duty_once
    assert not Plant(lego).duty_once and Plant(lego, [parse_effect("gain:gain=0.8")]).duty_once


class _HookedCoulomb(object):
    """A Coulomb friction whose steer_torque is overridden (the same numbers): the general hook path."""

    @staticmethod
    def make(torque_nm):
        from ev3bike.physics.effectbase import TorqueEffect
        from ev3bike.physics.effects import Coulomb

        class Hooked(Coulomb):
            def steer_torque(self, torque, states, ctx):
                return TorqueEffect.steer_torque(self, torque, states, ctx)
        return Hooked(torque_nm=torque_nm)


@pytest.mark.parametrize("others", [(), ("gain:gain=0.6",), ("deadzone:width=0.05", "battery"),
                                    ("gyro_bias:rate_dps_per_s=0.2",), ("backlash:width_rad=0.05",),
                                    ("backlash:width_rad=0.05", "gain:gain=0.7")])
def test_a_rate_torque_alone_steps_outside_the_hook_path_as_through_it(lego, others, monkeypatch):
    """Coulomb friction as the substep's only hook (with memoryless duty maps, a gyro effect, steer
    play): Plant.step_floats asks its ``friction_of_rate`` at each substep's rate, without the
    general hook path (a context, _hooks_in); float for float the bike stepped through that path
    (the same friction behind an overridden steer_torque), with runs, a write inside a run
    (``then``), a speed each substep (``speeds``), limits ending runs, and single steps of a tick."""
    from ev3bike.physics.effects import Coulomb, parse_effect
    from ev3bike.sim.drive import DriveMotor

    def plant(coulomb):
        return Plant(lego, [coulomb] + [parse_effect(e) for e in others])

    fast, slow = plant(Coulomb(torque_nm=0.006)), plant(_HookedCoulomb.make(0.006))
    assert fast.rate_friction is not None and slow.rate_friction is None
    calls = []
    general = Plant._hooks_in
    monkeypatch.setattr(Plant, "_hooks_in", lambda self, *a: (calls.append(self), general(self, *a))[1])
    drive = DriveMotor([60, 90], [0.355, 0.525], 0.041, 0.3)
    rng = np.random.default_rng(12)
    f1 = fast.initial_state([0.01, 0.0, 0.0, 0.0])
    f2 = np.array(f1)
    x1 = x2 = f1[:fast.n_mech].tolist()
    dt = fast.max_substep_s
    ended = set()
    for trial in range(300):
        n = int(rng.integers(1, 11))
        u, u_then = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6)
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        then = (int(rng.integers(1, n)), u_then) if n > 1 and trial % 2 else None
        speeds = drive.speeds_ahead(90, dt, n) if trial % 3 == 1 else None
        speed = 0.5 if speeds is None else speeds[0]
        limits = (abs(x1[1]) + abs(rng.normal(0.0, 2e-4)) if trial % 4 == 0 else None, 0.6)
        t = trial * 10 * dt
        if trial % 5 == 4:                      # a tick's substeps cut by the plant, one call
            x1 = fast.step_floats(x1, u, speed, 0.01, t0, t1, t, 7.6, f1)
            x2 = slow.step_floats(x2, u, speed, 0.01, t0, t1, t, 7.6, f2)
        else:
            x1 = fast.step_floats(x1, u, speed, dt, t0, t1, t, 7.6, f1, n, limits, then, speeds)
            x2 = slow.step_floats(x2, u, speed, dt, t0, t1, t, 7.6, f2, n, limits, then, speeds)
            ended.add(fast.steps_done < n)
            assert fast.steps_done == slow.steps_done, trial
        if speeds is not None:
            drive.roll(90, dt, n, 0.0)
        assert x1 == x2 and f1[fast.n_mech:].tolist() == f2[fast.n_mech:].tolist(), trial
        assert all(type(v) is float for v in x1), trial
        if abs(x1[0]) > 0.3:
            x1 = x2 = [0.01] + [0.0] * (fast.n_mech - 1)
    assert ended == {True, False}                                # runs whole and ended by the limits
    assert calls and all(p is slow for p in calls)               # the fast plant never took the hook path


def test_only_a_lone_rate_torque_with_memoryless_duties_skips_the_hook_path(lego):
    from ev3bike.physics.effectbase import TorqueEffect
    from ev3bike.physics.effects import Coulomb, parse_effect

    class Stateful(Coulomb):                    # a friction with a state of its own: its hook may read it
        n_states = 1

    class Timed(TorqueEffect):                  # a torque hook of its own (reads the time)
        float_hooks = True

        def friction_nm(self, rate):
            return 0.001 * rate

        def steer_torque(self, torque, states, ctx):
            return torque - self.friction_nm(ctx.steer_rate) * ctx.t

    coulomb = "coulomb:torque_nm=0.005"
    for specs in (["gain:gain=0.6", coulomb], [coulomb, "battery"], [coulomb, "gyro_scale:scale=1.1"]):
        assert Plant(lego, [parse_effect(e) for e in specs]).rate_friction is not None, specs
    for specs in ([coulomb, "delay:delay_s=0.02"], [coulomb, "lag:tau_s=0.03"], [coulomb, coulomb],
                  [coulomb, "speed:v_mps=0.4"], ["gain:gain=0.6"], []):
        assert Plant(lego, [parse_effect(e) for e in specs]).rate_friction is None, specs
    assert Plant(lego, [Stateful(torque_nm=0.005)]).rate_friction is None
    assert Plant(lego, [Timed()]).rate_friction is None
    assert Plant(lego, [_HookedCoulomb.make(0.005)]).rate_friction is None


def test_measure_floats_reads_what_measure_reads(lego):
    """The simulated bike's reads (plain floats) are measure's numbers to the bit, without effects,
    with the library's gyro effects (which take floats) and with steer play; an effect that does
    not take floats, and the motor off the bike, are refused."""
    from ev3bike.physics.effects import parse_effect
    from ev3bike.testing.hidden_effects import GyroCubic
    rng = np.random.default_rng(3)
    for effects in ([], ["gyro_bias:rate_dps_per_s=0.7"], ["gyro_scale:scale=1.3", "gyro_bias", "deadzone"]):
        plant = Plant(lego, [parse_effect(e) for e in effects])
        for _ in range(50):
            s = plant.initial_state(rng.normal(scale=0.3, size=4))
            t, speed = float(rng.uniform(0, 60)), float(rng.uniform(0, 0.6))
            angle, gyro = plant.measure(s, t=t, speed=speed, battery_v=7.7)
            assert plant.measure_floats(s[:4].tolist(), s, t, speed, 7.7) == (float(angle), float(gyro))
    with pytest.raises(ValueError, match="effects that take floats"):
        Plant(lego, [GyroCubic()]).measure_floats([0.0] * 4)
    plant = Plant(lego, [parse_effect("backlash:width_rad=0.05"), parse_effect("gyro_bias:rate_dps_per_s=0.7")])
    for _ in range(50):                                     # steer play: the encoder sits on the motor shaft
        s = plant.initial_state(rng.normal(scale=0.3, size=4))
        s[4:6] = rng.normal(scale=0.3, size=2)
        t, speed = float(rng.uniform(0, 60)), float(rng.uniform(0, 0.6))
        angle, gyro = plant.measure(s, t=t, speed=speed, battery_v=7.7)
        assert plant.measure_floats(s[:6].tolist(), s, t, speed, 7.7) == (float(angle), float(gyro))
    with pytest.raises(ValueError, match="not the bench"):
        Plant(lego, bench_inertia=0.0).measure_floats([0.0] * 4)


def test_plants_of_one_bike_share_their_substep_maps_and_another_bike_does_not(lego, monkeypatch):
    """``M(V)`` is computed once per speed for every plant of the same matrices in a process (a sweep's
    later rides drive the same speed ramp); a bike with another motor computes its own, and gets the
    same numbers as a plant that computed everything itself."""
    import dataclasses
    computed = []
    scalar_map = Plant._scalar_map

    def counting(self, v, h, out=None):
        computed.append((id(self), v))
        return scalar_map(self, v, h, out)
    monkeypatch.setattr(Plant, "_scalar_map", counting)
    x, speed = [0.01, -0.02, 0.03, 0.04], 0.41234567891    # a speed no other test steps at
    first, again = Plant(lego), Plant(load_params("lego"))   # the same bike, its file read again
    a = first.step_floats(x, 0.2, speed, 0.01)
    assert len(computed) == 1                                # five substeps, one speed: one map
    b = again.step_floats(x, 0.2, speed, 0.01)
    assert len(computed) == 1 and b == a                     # found, not computed
    weaker = dataclasses.replace(lego, motor=dataclasses.replace(lego.motor, kt_over_ra=0.5 * lego.motor.kt_over_ra))
    other = Plant(weaker)
    c = other.step_floats(x, 0.2, speed, 0.01)
    assert len(computed) == 2 and c != a                     # its own map: another motor, another step
    # the map found is the very one computed: the steps agree with numpy's Plant.step to rounding
    s = first.step(first.initial_state(x), 0.2, speed, 0.01)
    assert np.max(np.abs(np.array(b) - s[:4])) < 1e-15


def test_the_shared_maps_are_kept_for_a_few_bikes_only(lego, monkeypatch):
    """A process that builds plants of many bikes (a lab fit per parameter value, a sweep over
    parameters) keeps the shared maps of the SHARED_BIKES_KEPT most recent ones: the older ones are
    dropped, and a plant of a dropped bike computes its maps again, to the same numbers."""
    import dataclasses

    from ev3bike.physics import plant as plant_module
    monkeypatch.setattr(plant_module, "shared_rows", {})
    computed = []
    scalar_map = Plant._scalar_map

    def counting(self, v, h, out=None):
        computed.append(v)
        return scalar_map(self, v, h, out)
    monkeypatch.setattr(Plant, "_scalar_map", counting)

    def bike(scale):
        return dataclasses.replace(lego, motor=dataclasses.replace(lego.motor, beta=scale * lego.motor.beta))
    x, speed = [0.01, -0.02, 0.03, 0.04], 0.4321
    first = Plant(bike(1.0)).step_floats(x, 0.2, speed, 0.01)
    for i in range(1, plant_module.SHARED_BIKES_KEPT + 3):
        Plant(bike(1.0 + 0.1 * i)).step_floats(x, 0.2, speed, 0.01)
        assert len(plant_module.shared_rows) == min(i + 1, plant_module.SHARED_BIKES_KEPT)
    n = len(computed)
    recent = Plant(bike(1.0 + 0.1 * (plant_module.SHARED_BIKES_KEPT + 2)))    # the newest: still shared
    recent.step_floats(x, 0.2, speed, 0.01)
    assert len(computed) == n
    again = Plant(bike(1.0)).step_floats(x, 0.2, speed, 0.01)              # the first: dropped long ago
    assert len(computed) == n + 1 and again == first
    assert len(plant_module.shared_rows) == plant_module.SHARED_BIKES_KEPT


def test_maps_computed_ahead_are_the_maps_computed_one_by_one(lego, monkeypatch):
    """``prefetch_maps`` (a drive's speed ramp, a numpy call per map entry) keeps for each speed
    exactly the map ``step_floats`` would compute for it (the same BLAS kernel, a block of a
    multiple of 4 rows): a ride steps the same with and without it."""
    from ev3bike.physics import plant as plant_module
    from ev3bike.sim.drive import DriveMotor
    monkeypatch.setattr(plant_module, "shared_rows", {})
    monkeypatch.setattr(plant_module, "block_maps_agree", None)
    drive = DriveMotor((60, 70, 80, 90, 100), (0.355, 0.42, 0.46, 0.525, 0.59), 0.041, 0.3)
    speeds = drive.speeds_ahead(90, 0.002, 3000)
    for _ in range(3000):                                # the speeds step() reaches, to the bit
        drive.step(90, 0.002)
    assert drive.speed_mps == speeds[-1] and len(set(speeds)) > 2500
    ahead = Plant(lego)
    for i in range(0, len(speeds), 253):                 # blocks of 253: each padded to 256
        ahead.prefetch_maps(speeds[i:i + 253], 0.002)
    assert plant_module.block_maps_agree is True
    assert all(ahead.has_map(v, 0.002) for v in speeds)
    for v in speeds:
        assert list(ahead._rows[(v, 0.002)]) == ahead._scalar_map(v, 0.002).tolist(), v
    x = [0.01, -0.02, 0.03, 0.04]
    monkeypatch.setattr(plant_module, "shared_rows", {})
    fresh = Plant(lego)                                  # computes each map itself
    assert not fresh.has_map(speeds[10], 0.002)
    assert fresh.step_floats(x, 0.2, speeds[10], 0.002) == ahead.step_floats(x, 0.2, speeds[10], 0.002)
    monkeypatch.setattr(plant_module, "block_maps_agree", False)     # a numpy or BLAS that rounds otherwise
    before = len(fresh._rows)
    fresh.prefetch_maps(speeds[100:200], 0.002)
    assert len(fresh._rows) == before                    # nothing kept: each map computed when met


def test_a_runs_substeps_in_one_mode_at_once_are_those_rk4_substeps_rounding_aside(lego):
    """PlayFloats.step_segment (play_segment_map: a run's RK4 substeps in one contact mode composed,
    in the gap as 2-ms substeps and an odd 1-ms one last) against those substeps of the piecewise
    RK4 itself (PlayFloats.rk4_substep) one after the other, on random states in the gap and with
    the teeth touching either way, near the edges too, runs of 2 to 10 substeps: it steps exactly the
    substeps before the first one whose RK4 stages (as the two-body derivative sees them) leave the
    state's mode by less than MODE_EDGE_MARGIN_RAD (in the gap the state too), and their end is
    that of the piecewise RK4 to a few ulps of the states' size (measured at most ~30)."""
    from ev3bike.physics.effects import parse_effect
    from ev3bike.physics.playfloats import MODE_EDGE_MARGIN_RAD, segment_steps
    play = Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats()
    b, h, edge = play.half_width, 0.001, MODE_EDGE_MARGIN_RAD
    f = _play_derivative(play.plant)
    rng = np.random.default_rng(5)

    def stage_gaps(y, v, H, args):
        """The gaps at RK4's four stages of a substep of ``H`` from ``y``, and its end."""
        k1 = f(*y, v, v * v, *args)
        y2 = [a + 0.5 * H * d for a, d in zip(y, k1)]
        k2 = f(*y2, v, v * v, *args)
        y3 = [a + 0.5 * H * d for a, d in zip(y, k2)]
        k3 = f(*y3, v, v * v, *args)
        y4 = [a + H * d for a, d in zip(y, k3)]
        return [z[4] - z[1] for z in (y, y2, y3, y4)], play.rk4_substep(y, v, H, *args)

    outcomes = {}
    for _ in range(3000):
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        side = int(rng.choice([-1, 0, 1]))
        y[4] = y[1] + (side * (b + abs(rng.normal(0.0, 0.003))) if side else rng.uniform(-b, b))
        y = tuple(y.tolist())
        v, n = float(rng.choice([0.0, 0.41])), int(rng.integers(2, 11))
        args = tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
        got, done = play.step_segment({}, y, v, h, n, *args, None)
        # the piecewise RK4's substeps while every stage stays in the mode (by the margin; a stage
        # within 1e-12 of it, where rounding may decide, ends the comparison)
        inside = ((lambda g: g - b > edge) if side > 0 else (lambda g: g + b < -edge) if side < 0
                  else (lambda g: -b + edge < g < b - edge))
        z, stepped, unclear = y, 0, False
        for j, H in enumerate(segment_steps(h, n, side != 0)):
            gaps, end = stage_gaps(z, v, H, args)
            checked = gaps[1:] if j == 0 and side else gaps
            unclear = any(abs(abs(g) - (b - edge if not side else b + edge)) < 1e-12 for g in checked)
            if unclear or not all(inside(g) for g in checked):
                break
            z, stepped = end, stepped + round(H / h)
        if unclear:
            continue
        assert done == stepped
        assert np.max(np.abs(np.subtract(got, z))) <= 64 * np.spacing(max(1.0, np.max(np.abs(z))))
        key = (side, "all" if done == n else "some" if done else "none")
        outcomes[key] = outcomes.get(key, 0) + 1
    # every mode through whole runs, runs cut short and runs declined
    assert all(outcomes.get((side, k), 0) > 20 for side in (-1, 0, 1) for k in ("all", "some", "none"))


def test_the_substep_a_segment_finds_leaving_the_mode_takes_the_piecewise_rk4_at_once(lego):
    """PlayFloats.run: where a segment ends before a substep whose RK4 stages leave the mode
    (PlayFloats.step_segment's ``leaves``), that substep is the piecewise RK4 (rk4_substep) at once, not
    another segment and the mode's map, each of which would find the same first; with the teeth
    touching (1-ms steps) its stages do leave the mode, as the derivative sees them. Where a limit
    ends the segment, the next substep goes by the mode's map as before."""
    from ev3bike.physics.effects import parse_effect
    play = Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats()
    b, h, v = play.half_width, 0.001, 0.41
    f = _play_derivative(play.plant)
    rng = np.random.default_rng(8)
    calls = []
    for name in ("rk4_substep", "mode_substep", "step_segment"):
        method = getattr(play, name)
        setattr(play, name, lambda *a, _m=method, _n=name: (calls.append((_n, play.leaves, a)), _m(*a))[1])
    play.mode_substep((0.0,) * 6, v, h, 0.0, 0.0, 0.0)
    play.mode_substep((0.0,) * 6, v, h, 0.0, 0.0, 0.0)          # the speed met again: the run takes segments
    taken = {0: 0, 1: 0}
    limited = 0
    for _ in range(2000):
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        side = int(rng.choice([-1, 0, 1]))
        y[4] = y[1] + (side * (b + abs(rng.normal(0.0, 0.003))) if side else rng.uniform(-b, b))
        args = tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
        limits = (abs(y[1] + 0.004 * y[3]), 10.0) if rng.uniform() < 0.3 else None    # the steer's, ~4 ms on
        del calls[:]
        play.run(tuple(y.tolist()), v, h, int(rng.integers(2, 11)), *args, limits)
        for (name, _, _), (after, leaves, a) in zip(calls, calls[1:]):
            if name != "step_segment":
                continue
            if leaves:
                assert after == "rk4_substep"
                z = a[0]
                contact = abs(z[4] - z[1]) > b
                taken[contact] += 1
                if contact and abs(abs(z[4] - z[1]) - b) > 1e-12:
                    assert _rk4_stage_modes(f, z, a[1:], b) != {1 if z[4] - z[1] > b else 2}
            else:
                assert after != "rk4_substep"
                limited += after == "mode_substep" and limits is not None
    assert min(taken.values()) > 50 and limited > 10


@pytest.mark.parametrize("specs", [(), ("gain:gain=0.7",), ("deadzone:width=0.08",), ("coulomb:torque_nm=0.006",),
                                   ("lag:tau_s=0.03",), ("backlash:width_rad=0.05",),
                                   ("backlash:width_rad=0.05", "gain:gain=0.6")])
def test_a_run_with_the_duty_changed_from_a_substep_on_is_the_two_runs(lego, specs):
    """``step_floats``' ``then=(k, u_then)`` (the world's steer write inside a tick's run of substeps):
    the same floats, the effects' states and the substeps stepped included, as a run of ``k``
    substeps at ``u`` and then, unless its limits ended it, one of the rest at ``u_then`` from its
    time on; with the run ended by the end stop before the change, at it and after it. With steer
    play the same substeps, the segments composed across the change (PlayFloats.step_segment's
    ``switch``), rounding aside: within 64 ulps of the states' size, the same substeps stepped."""
    from ev3bike.physics.effects import parse_effect
    one, two = (Plant(lego, [parse_effect(e) for e in specs]) for _ in range(2))
    dt = min(0.002, one.max_substep_s)
    rng = np.random.default_rng(8)
    f1 = one.initial_state([0.01, 0.0, 0.0, 0.0])
    f2 = np.array(f1)
    x = f1[:one.n_mech].tolist()
    if one.play:
        # the speed met twice by both (its segments are taken from the next run on): the two paths
        # then take the same substeps from the first trial on
        for plant in (one, two):
            for _ in range(2):
                plant.play_floats().mode_substep(tuple(x), 0.5, dt, 0.0, 0.0, 0.0)
    ended = set()
    for trial in range(300):
        n = int(rng.integers(2, 11))
        k = int(rng.integers(1, n))
        u, u_then, torque = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.normal(0.0, 3e-3, 2)
        t = trial * 10 * dt
        # an end stop just past the steer now on every third run: the run may end anywhere in it
        limits = (abs(x[1]) + abs(rng.normal(0.0, 2e-4)) if trial % 3 == 0 else None, 0.6)
        y1 = one.step_floats(x, u, 0.5, dt, torque[0], torque[1], t, 7.6, f1, n, limits, (k, u_then))
        done1 = one.steps_done
        y2 = two.step_floats(x, u, 0.5, dt, torque[0], torque[1], t, 7.6, f2, k, limits)
        done2 = two.steps_done
        stopped = abs(y2[0]) >= 0.6 or (limits[0] is not None and abs(y2[1]) > limits[0])
        if done2 == k and not stopped:          # a run ended by its limits at its last substep ends there
            y2 = two.step_floats(y2, u_then, 0.5, dt, torque[0], torque[1], t + k * dt, 7.6, f2, n - k, limits)
            done2 += two.steps_done
        if one.play:
            assert done1 == done2, trial
            assert np.max(np.abs(np.subtract(y1, y2))) <= 64 * np.spacing(max(1.0, np.max(np.abs(y2)))), trial
        else:
            assert (y1, done1) == (y2, done2), trial
        assert f1[one.n_mech:].tolist() == f2[one.n_mech:].tolist(), trial
        ended.add("whole" if done1 == n else "before" if done1 < k else "at" if done1 == k else "after")
        x = y1 if abs(y1[0]) < 0.3 else f1[:one.n_mech].tolist()
    assert ended == {"whole", "before", "at", "after"}
    if one.play:                                         # segments across the change were taken
        assert any(switch for _, switch in one.play_floats().segments[(0.5, dt)])


@pytest.mark.parametrize("specs", [(), ("gain:gain=0.7",), ("coulomb:torque_nm=0.006",), ("lag:tau_s=0.03",),
                                   ("speed:v_mps=0.4",), ("backlash:width_rad=0.05",),
                                   ("backlash:width_rad=0.05", "gain:gain=0.6"),
                                   ("backlash:width_rad=0.05", "coulomb:torque_nm=0.006")])
def test_a_run_at_a_speed_of_its_own_each_substep_is_the_substeps_one_by_one(lego, specs):
    """``step_floats``' ``speeds`` (the world's runs on a drive's ramp): the same floats, the effects'
    states included, as the substeps one at a time, each at its speed; with a duty change inside
    the run (``then``) too. With steer play too (PlayFloats.run's substeps at their own speeds, the
    play crossed as the duty reverses), alone, with a memoryless duty (run once) and with a hook a
    substep (Coulomb)."""
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim.drive import DriveMotor
    one, two = (Plant(lego, [parse_effect(e) for e in specs]) for _ in range(2))
    drive = DriveMotor([60, 90], [0.355, 0.525], 0.041, 0.3)
    rng = np.random.default_rng(9)
    f1 = one.initial_state([0.01, 0.0, 0.0, 0.0])
    f2 = np.array(f1)
    k = one.n_mech
    x1 = x2 = f1[:k].tolist()
    dt = min(0.002, one.max_substep_s)                   # with play the world's 1 ms
    n = round(0.01 / dt)
    gaps = []
    for tick in range(200):
        speeds = drive.speeds_ahead(90, dt, n)
        u, u_then, torque = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.normal(0.0, 3e-3, 2)
        then = (2, u_then) if tick % 2 else None
        x1 = one.step_floats(x1, u, speeds[0], dt, torque[0], torque[1], tick * n * dt, 7.6, f1, n, None, then, speeds)
        for i, v in enumerate(speeds):
            x2 = two.step_floats(x2, u_then if then and i >= 2 else u, v, dt, torque[0], torque[1],
                                 (tick * n + i) * dt, 7.6, f2)
        drive.roll(90, dt, n, 0.0)
        assert x1 == x2 and f1[k:].tolist() == f2[k:].tolist(), tick
        gaps.append(x1[4] - x1[1] if k == 6 else 0.0)
    assert speeds[0] != speeds[-1] and abs(x1[1]) > 1e-3        # still on the ramp; it moved
    if k == 6:
        assert max(np.abs(gaps)) > 0.025                          # the teeth touched (the play crossed)


def test_a_segment_looks_at_its_steps_states_only_where_its_bound_does_not_keep_them_inside_the_limits(lego):
    """PlayFloats.step_segment's limits: where the most its inputs can move a step's lean and steer (the
    sum of each input's size times its largest coefficient over the steps, with room for rounding), both
    limits in one sum (each input's larger share of a limit), keeps every step inside, it does not unpack
    the steps' states; elsewhere it does, and either way it steps exactly the steps before the first beyond a
    limit (|lean| >= the ground's, |steer| > the stop's), on random runs in the gap and in contact with limits
    from inside the steps' range to far off, the steer's stop or none."""
    from ev3bike.physics.effects import parse_effect
    play = Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats()
    b, h, v = play.half_width, 0.001, 0.41
    rng = np.random.default_rng(12)
    looked, far, near = [], 0, 0
    for _ in range(3000):
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        side = int(rng.choice([-1, 0, 1]))
        y[4] = y[1] + (side * (b + abs(rng.normal(0.0, 0.003))) if side else rng.uniform(-0.9 * b, 0.9 * b))
        y = tuple(y.tolist())
        n = int(rng.integers(2, 11))
        args = tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
        segments = {}
        _, done = play.step_segment(segments, y, v, h, n, *args, None)
        if not done:
            continue
        (key, segment), = segments.items()
        product, rows, ends, unpack_stages, unpack_states, reach = segment[:6]
        offset = b * side
        x = np.array(y[:4] + (y[4] - y[1] - offset, y[5] - y[3]) + args + (args[0],))
        steps = ends.index(done) + 1
        assert segment[6].tolist() == product(x).tolist()       # the product filled the segment's own array
        leans, steers = np.abs(product(x)[0:6 * steps:6]), np.abs(product(x)[1:6 * steps:6])
        scale = float(rng.choice([0.5, 0.9, 1.1, 3.0]))
        stop = max(steers.max() * scale, 1e-9) if rng.uniform() < 0.8 else None
        limits = (stop, max(leans.max() * (4.0 - scale), 1e-9))
        shares = [a / limits[1] if stop is None else max(a / limits[1], c / stop) for a, c in zip(*reach)]
        bound = float(np.dot(shares, np.abs(x)))
        beyond = [k for k in range(steps) if leans[k] >= limits[1] or (stop is not None and steers[k] > stop)]
        spied = lambda *a: (looked.append(1), unpack_states(*a))[1]
        segments[key] = segment[:4] + (spied,) + segment[5:]
        del looked[:]
        _, stepped = play.step_segment(segments, y, v, h, n, *args, limits)
        assert stepped == (ends[beyond[0] - 1] if beyond and beyond[0] else 0 if beyond else done)
        if bound < 0.999:
            assert not looked                            # kept inside by the bound: the states not unpacked
            far += 1
        elif beyond:
            assert looked
            near += 1
    assert far > 100 and near > 100


def test_steer_play_without_hooks_goes_to_plays_run_without_the_general_set_up(lego):
    """Plant.step_floats with steer play and no effect's hook hands its substeps to PlayFloats.run at once
    (the general path's set-up, which works out the grid's substep from ``t``, is not run), as that path
    would (the same call: the same numbers as the general path's step_floats with a hook that changes
    nothing, a gain of 1), one by one, in runs, and with the write within a run (``then``)."""
    from ev3bike.physics.effects import parse_effect

    class Instant(float):
        """A time that says when the general path divides it by the substep."""
        def __truediv__(self, other):
            divided.append(1)
            return float(self) / other

    divided = []
    alone = Plant(lego, [parse_effect("backlash:width_rad=0.05")])
    hooked = Plant(lego, [parse_effect("backlash:width_rad=0.05"), parse_effect("gain:gain=1.0")])
    assert hooked.duty_once
    s1, s2 = alone.initial_state([0.01, 0.0, 0.0, 0.0]), hooked.initial_state([0.01, 0.0, 0.0, 0.0])
    x1, x2 = s1[:6].tolist(), s2[:6].tolist()
    rng = np.random.default_rng(4)
    gaps = []
    for k in range(100):
        u, u_then = rng.uniform(-0.6, 0.6, 2).tolist()
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        run = dict(substeps=10, limits=(0.7, 0.5), then=(3, u_then) if k % 2 else None) if k % 3 else {}
        x1 = alone.step_floats(x1, u, 0.41, 0.001, t0, t1, Instant(0.01 * k), 7.6, s1, **run)
        x2 = Plant.step_floats(hooked, x2, u, 0.41, 0.001, t0, t1, 0.01 * k, 7.6, s2, **run)
        assert x1 == x2 and alone.steps_done == hooked.steps_done, k
        gaps.append(abs(x1[4] - x1[1]))
    assert not divided                                   # play's run at once
    assert max(gaps) > 0.025 > min(gaps)                 # in the gap and with the teeth touching


@pytest.mark.parametrize("specs", [("gain:gain=0.6",), ("deadzone:width=0.05", "battery"), ("saturation:limit=0.3",)])
def test_steer_play_with_memoryless_duty_maps_goes_to_plays_run_as_the_general_path_does(lego, monkeypatch, specs):
    """Steer play whose only hooks are memoryless duty maps (``duty_once``) has Plant._play_duty_step_floats as
    its step_floats: the maps once at the call's first substep and at the write's, then play's run, without
    the general path's set-up: float for float the general path (Plant.step_floats on the class), one by one,
    in runs with the end stop near, with the write within a run (``then``), at a ramp's speeds, on the stand's
    torques (to play's run too, at rest and on a ramp), and the general path not run. A play with a hook a
    substep (a delay, Coulomb friction, a lag) keeps the general path."""
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim.drive import DriveMotor

    def plant():
        return Plant(lego, [parse_effect("backlash:width_rad=0.05")] + [parse_effect(e) for e in specs])

    fast, slow = plant(), plant()
    assert fast.duty_once and fast.step_floats.__func__ is Plant._play_duty_step_floats
    general = Plant.step_floats
    calls = []
    monkeypatch.setattr(Plant, "step_floats", lambda *a, **k: (calls.append(1), general(*a, **k))[1])
    s1, s2 = fast.initial_state([0.01, 0.0, 0.0, 0.0]), slow.initial_state([0.01, 0.0, 0.0, 0.0])
    x1, x2 = s1[:6].tolist(), s2[:6].tolist()
    drive = DriveMotor([60, 90], [0.355, 0.525], 0.041, 0.3)
    rng = np.random.default_rng(5)
    gaps, ended = [], 0
    for k in range(300):
        u, u_then = rng.uniform(-1.2, 1.2, 2).tolist()
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        speeds = drive.speeds_ahead(90, 0.001, 10) if k % 4 == 1 else None
        speed = 0.41 if speeds is None else speeds[0]
        limits = (abs(x1[1]) + abs(rng.normal(0.0, 2e-4)), 0.5) if k % 5 == 0 else (0.7, 0.5)
        run = dict(substeps=10, limits=limits, then=(3, u_then) if k % 2 else None, speeds=speeds) if k % 3 else {}
        x1 = fast.step_floats(x1, u, speed, 0.001, t0, t1, 0.01 * k, 7.6, s1, **run)
        x2 = general(slow, x2, u, speed, 0.001, t0, t1, 0.01 * k, 7.6, s2, **run)
        assert x1 == x2 and fast.steps_done == slow.steps_done, k
        ended += run.get("substeps", 1) > fast.steps_done
        gaps.append(abs(x1[4] - x1[1]))
        if speeds is not None:
            drive.roll(90, 0.001, 10, 0.0)
    assert max(gaps) > 0.025 > min(gaps) and ended       # in the gap and with the teeth touching; runs ended early
    # the stand's torques (at rest, with the scrub; pressed on a ramp, without): play's run too, the same floats
    assert fast.takes_torques
    x1 = x2 = [0.01, 0.0, 0.0, 0.0, 0.03, 0.0]          # the teeth touching
    for speeds in (None, drive.speeds_ahead(90, 0.001, 10)):
        torques = (lambda lean, rate: -0.1 * lean - 0.02 * rate, None if speeds else lambda rate: -0.01 * rate)
        speed = 0.0 if speeds is None else speeds[0]
        x1 = fast.step_floats(x1, 0.2, speed, 0.001, 0.0, 1e-3, 3.0, 7.6, s1, 10, (0.7, 0.5), (4, -0.3), speeds,
                              torques)
        x2 = general(slow, x2, 0.2, speed, 0.001, 0.0, 1e-3, 3.0, 7.6, s2, 10, (0.7, 0.5), (4, -0.3), speeds, torques)
        assert x1 == x2 and fast.steps_done == slow.steps_done == 10
    assert not calls                                     # the general path not run
    for other in (("delay:delay_s=0.02",), ("coulomb:torque_nm=0.005",), ("lag:tau_s=0.03",)):
        hooked = Plant(lego, [parse_effect("backlash:width_rad=0.05")] + [parse_effect(e) for e in other])
        assert not hooked.duty_once and "step_floats" not in vars(hooked)


def test_a_segment_ends_before_the_first_step_beyond_a_limit_in_its_middle_too(lego):
    """PlayFloats.step_segment with ``limits`` (Plant.step_floats' contract: a run ends after the first
    substep beyond the end stop or the ground; a segment stops before it, and the run takes that one
    by itself): with the teeth touching, where the steer's size peaks inside a segment (the motor
    turning the fork's rate round within it), a limit between the peak and every other step's size
    before it and at the end puts a middle step beyond and the end inside. The segment must step
    exactly the substeps before the peak's, as the piecewise RK4 one by one (mode_substep) finds
    them: a check at the segment's end alone would step through the end stop's substeps."""
    from ev3bike.physics.effects import parse_effect
    play = Plant(lego, [parse_effect("backlash:width_rad=0.05")]).play_floats()
    b, h = play.half_width, 0.001
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(3000):
        y = rng.normal(0.0, [0.05, 0.1, 0.5, 1.0, 0.0, 1.0])
        side = int(rng.choice([-1, 1]))
        y[4] = y[1] + side * (b + abs(rng.normal(0.0, 0.003)))
        y = tuple(y.tolist())
        n = int(rng.integers(4, 11))
        args = tuple(rng.normal(0.0, [0.05, 0.003, 0.003]).tolist())
        _, done = play.step_segment({}, y, 0.41, h, n, *args, None)
        if done != n:
            continue                        # the run leaves the mode: not this test's case
        z, sizes = y, []
        for _ in range(n):
            z = play.mode_substep(z, 0.41, h, *args)
            sizes.append(abs(z[1]))
        peak = int(np.argmax(sizes))
        others = max(sizes[:peak] + [sizes[-1]]) if peak else None
        if not 0 < peak < n - 1 or sizes[peak] - others < 1e-7:
            continue
        limit = 0.5 * (sizes[peak] + others)
        _, stepped = play.step_segment({}, y, 0.41, h, n, *args, (limit, 10.0))
        assert stepped == peak, (sizes, limit)
        checked += 1
    assert checked > 50


@pytest.mark.parametrize("specs", [(), ("gain:gain=0.6",), ("coulomb:torque_nm=0.006",),
                                   ("coulomb:torque_nm=0.006", "deadzone:width=0.05"), ("gyro_bias:rate_dps_per_s=0.2",),
                                   ("backlash:width_rad=0.05",), ("backlash:width_rad=0.05", "gain:gain=0.6")])
def test_a_run_with_torques_of_the_state_is_the_substeps_one_by_one(lego, specs):
    """``step_floats``' ``torques=(lean_of, steer_of)`` (the world's stand and tyre scrub at rest): each
    substep's torques ``lean_of(lean, lean_rate) + torque_theta`` and ``steer_of(steer_rate) +
    torque_delta`` from the fork's state it begins with: the same floats as the substeps one at a time
    given those sums, runs ended by the limits included, with memoryless duty maps (run once) and a rate's
    friction, and with steer play (alone or with a gain: each substep by its mode's map, as one by one);
    on a ramp too (``speeds``) and without a steer torque of the state (``steer_of`` None: ``torque_delta``
    alone, the world's stand pressed past the scrub's fade); refused with steer play and a friction, or
    other hooks a substep."""
    import math
    from ev3bike.physics.effects import parse_effect

    def lean_of(lean, rate):
        return -(2.0 * (lean - 0.001) + 0.05 * rate)

    def steer_of(rate):
        return -0.02 * math.tanh(rate / 0.1)

    run, one = (Plant(lego, [parse_effect(e) for e in specs]) for _ in range(2))
    assert run.takes_torques
    rng = np.random.default_rng(13)
    start = [0.01, 0.0, 0.0, 0.0] + [0.0, 0.0] * (run.n_mech == 6)     # with steer play the shaft's two
    x = start
    s_run, s_one = run.initial_state(x[:4]), one.initial_state(x[:4])
    dt = min(0.002, run.max_substep_s)              # the world's substep (play's 1 ms: one a call one by one)
    ended = set()
    for trial in range(300):
        n = int(rng.integers(1, 11))
        u, u_then = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6)
        k = int(rng.integers(1, n)) if n > 1 else None
        t0, t1 = rng.normal(0.0, 3e-3, 2).tolist()
        limits = (abs(x[1]) + abs(rng.normal(0.0, 2e-4)) if trial % 3 == 0 else None, 0.6)
        t = trial * 10 * dt
        # every other run on a ramp (a speed each substep), half of those without a steer torque of the state
        speeds = (float(rng.uniform(0.2, 0.6)) + 1e-3 * np.arange(n)).tolist() if trial % 2 else [0.0] * n
        steer = None if trial % 4 == 1 else steer_of
        got = run.step_floats(x, u, speeds[0], dt, t0, t1, t, 7.6, s_run, n, limits, k and (k, u_then),
                              speeds if trial % 2 else None, (lean_of, steer))
        done = run.steps_done
        y = x
        for i in range(done):
            y = one.step_floats(y, u_then if k and i >= k else u, speeds[i], dt, lean_of(y[0], y[2]) + t0,
                                t1 if steer is None else steer_of(y[3]) + t1, t + i * dt, 7.6, s_one)
        assert got == y, trial
        stopped = abs(y[0]) >= 0.6 or (limits[0] is not None and abs(y[1]) > limits[0])
        assert done == n or stopped, trial
        ended.add(done < n)
        x = got if abs(got[0]) < 0.3 else start
    assert ended == {True, False}
    for spec in ("delay:delay_s=0.02", "lag:tau_s=0.03", ("backlash:width_rad=0.05", "coulomb:torque_nm=0.005")):
        plant = Plant(lego, [parse_effect(e) for e in ((spec,) if isinstance(spec, str) else spec)])
        s = plant.initial_state()
        assert not plant.takes_torques, spec
        for then in (None, (2, 0.3)):         # with the write inside too: refused, not stepped without them
            with pytest.raises(ValueError):
                plant.step_floats(s[:plant.n_mech].tolist(), 0.1, 0.0, dt, 0.0, 0.0, 0.0, None, s, 5, None, then,
                                  None, (lean_of, steer_of))
