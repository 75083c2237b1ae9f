"""The simulated bike's parts on their own: drive table, quantisers, noise, battery, kickstand."""
import math

import numpy as np
import pytest

from ev3bike.sim import sensors
from ev3bike.sim.battery import BatteryPack
from ev3bike.sim.drive import DriveMotor, table_speed_mps
from ev3bike.sim.kickstand import Kickstand
from ev3bike.sim.noise import HeldNoise

# The thesis's drive table (a comment in its Appendix A script).
TABLE_PCT = (60, 70, 80, 90, 100)
TABLE_MPS = (0.355, 0.42, 0.46, 0.525, 0.59)


@pytest.mark.parametrize("pct,mps", list(zip(TABLE_PCT, TABLE_MPS)))
def test_table_speed_at_the_thesis_entries(pct, mps):
    assert table_speed_mps(pct, TABLE_PCT, TABLE_MPS) == pytest.approx(mps)
    assert table_speed_mps(-pct, TABLE_PCT, TABLE_MPS) == pytest.approx(-mps)


def test_table_speed_between_entries_and_below_the_table():
    assert table_speed_mps(85, TABLE_PCT, TABLE_MPS) == pytest.approx((0.46 + 0.525) / 2)
    assert table_speed_mps(30, TABLE_PCT, TABLE_MPS) == pytest.approx(0.355 / 2)
    assert table_speed_mps(0, TABLE_PCT, TABLE_MPS) == 0.0


def test_drive_lag_is_first_order_and_the_encoder_follows_the_distance():
    drive = DriveMotor(TABLE_PCT, TABLE_MPS, wheel_radius_m=0.041, lag_s=0.3)
    travelled = 0.0
    for _ in range(300):                      # one lag time constant in 1 ms steps
        travelled += drive.step(90, 0.001)
    assert drive.speed_mps == pytest.approx(0.525 * (1 - math.exp(-1)), rel=1e-9)
    # the exact integral of v = 0.525 (1 - exp(-t/0.3)) over 0.3 s
    assert travelled == pytest.approx(0.525 * (0.3 - 0.3 * (1 - math.exp(-1))), rel=1e-9)
    assert drive.wheel_rad == pytest.approx(travelled / 0.041)
    assert drive.step(90, 0.001, rolling=False) == 0.0    # lying on its side: the wheel spins in the air


def test_quantisers():
    assert sensors.quantise(0.49) == 0.0 and sensors.quantise(0.5) == 1.0 and sensors.quantise(-0.5) == -1.0
    assert sensors.encoder_deg(math.radians(12.6)) == 13
    assert sensors.encoder_deg(math.radians(-12.4)) == -12
    assert sensors.gyro_dps(math.radians(3.4)) == 3
    assert sensors.gyro_dps(math.radians(1000.0)) == 440          # GYRO-RATE range
    assert sensors.ultrasonic_mm(1.2344) == 1234
    assert sensors.ultrasonic_mm(3.0) == 2550 and sensors.ultrasonic_mm(None) == 2550
    assert sensors.ultrasonic_mm(-0.1) == 0


def test_held_noise_has_its_variance_and_holds_its_samples():
    noise = HeldNoise.from_power(np.random.default_rng(3), 1.5e-6, 0.03)
    assert noise.std ** 2 == pytest.approx(5e-5)                   # appendix-a.m: varGyro = WN_power / WN_Ts
    samples = np.array([noise.value(0.03 * k + 0.001)[0] for k in range(20000)])
    assert samples.var() == pytest.approx(5e-5, rel=0.05)
    assert noise.value(0.03 * 19999 + 0.02)[0] == samples[-1]       # held within its sample time


def test_held_noise_does_not_depend_on_how_often_it_is_read():
    a = HeldNoise(np.random.default_rng(7), 1.0, 0.01)
    b = HeldNoise(np.random.default_rng(7), 1.0, 0.01)
    dense = [a.value(0.01 * k)[0] for k in range(100)]
    sparse = [b.value(0.01 * k)[0] for k in range(0, 100, 7)]
    assert sparse == dense[::7]
    with pytest.raises(ValueError):
        b.value(0.0)


def test_battery_sags_at_once_under_load_then_slowly():
    bat = BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15, motor_full_a=0.6)
    idle = bat.voltage_v
    bat.step((0, 90, 0), 0.001)
    after_step = bat.voltage_v
    assert idle - after_step == pytest.approx(0.25 * 0.6 * 0.9, rel=0.01)     # the ohmic dip
    for _ in range(20000):
        bat.step((0, 90, 0), 0.001)
    assert bat.voltage_v < after_step - 0.03                                 # polarisation over 20 s
    assert bat.charge_ah == pytest.approx((0.15 + 0.54) * 20.001 / 3600, rel=1e-3)


def test_kickstand_stalls_on_the_ground_and_clears_it_going_up():
    k = Kickstand(initial_deg=4.0, rate_dps_per_pct=10.2, lag_s=0.05, hold_deg=6.0, release_deg=15.0,
                  max_deg=110.0, stiffness_nm_per_rad=9.0, damping_nms_per_rad=0.5)
    for _ in range(500):
        k.step(-20, 0.001)
    assert k.phi_deg == 0.0 and k.stalled and k.speed_dps == 0.0
    assert k.motor_deg == pytest.approx(-4.0)
    assert k.support == 1.0
    assert k.lean_torque_nm(0.01, 0.0) == pytest.approx(-0.09)
    while k.motor_deg < 30.0 - 4.0:
        k.step(30, 0.001)
    assert k.support == 0.0 and k.lean_torque_nm(0.3, 1.0) == 0.0


def test_the_kickstands_lean_torque_of_its_support_is_the_formula_to_the_bit():
    """``Kickstand.lean_torque_of()`` (the world's runs: the support and constants looked up once) and
    ``lean_torque_nm`` give the module docstring's ``-s (k (theta - theta_rest) + c theta_dot)`` float
    for float, for supports from full to partial, zeros' signs included, and 0.0 clear of the ground."""
    k = Kickstand(initial_deg=0.0, rate_dps_per_pct=10.2, lag_s=0.05, hold_deg=6.0, release_deg=15.0,
                  max_deg=110.0, stiffness_nm_per_rad=9.3, damping_nms_per_rad=0.47, rest_lean_rad=0.0013)
    rng = np.random.default_rng(5)
    for phi in [0.0, 6.0] + rng.uniform(6.0, 15.0, 30).tolist() + [15.0, 40.0]:
        k.phi_deg = phi
        s = k.support
        torque = k.lean_torque_of()
        for lean, rate in [(0.0013, 0.0), (0.0013, -0.0), (0.0, 0.0)] + rng.normal(0.0, 0.05, (200, 2)).tolist():
            want = 0.0 if s == 0.0 else -s * (9.3 * (lean - 0.0013) + 0.47 * rate)
            for got in (torque(lean, rate), k.lean_torque_nm(lean, rate)):
                assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), (phi, lean, rate)


def test_the_kickstands_supports_ahead_are_its_steps_one_by_one():
    """``Kickstand.supports_ahead`` (the world's runs with the stand moving) gives the support after each
    of the next steps as :meth:`step` one at a time gives it, leaves the kickstand as it was, and
    ``lean_torque_of(supports)``'s ``i``-th call is ``lean_torque_nm`` at the ``i``-th support."""
    k, one = _kickstand(), _kickstand()
    rng = np.random.default_rng(3)
    seen = set()
    for duty in (-20, 30, 0, 15, -20, 8, 0, -20):
        for _ in range(4):
            n = int(rng.integers(1, 12))
            before = (k.speed_dps, k.phi_deg, k.motor_deg, k.stalled)
            supports = k.supports_ahead(duty, 0.002, n)
            assert (k.speed_dps, k.phi_deg, k.motor_deg, k.stalled) == before
            torque = k.lean_torque_of(supports)
            for s in supports:
                one.step(duty, 0.002)
                lean, rate = rng.normal(0.0, 0.05, 2).tolist()
                assert s == one.support and torque(lean, rate) == one.lean_torque_nm(lean, rate)
            k.step(duty, 0.002, n)
            assert (k.speed_dps, k.phi_deg, k.motor_deg, k.stalled) == (one.speed_dps, one.phi_deg, one.motor_deg,
                                                                        one.stalled)
            seen.update(supports)
    assert 1.0 in seen and any(0.0 < s < 1.0 for s in seen)     # on the ground and part-way


def _kickstand():
    return Kickstand(initial_deg=4.0, rate_dps_per_pct=10.2, lag_s=0.05, hold_deg=6.0, release_deg=15.0,
                     max_deg=110.0, stiffness_nm_per_rad=9.0, damping_nms_per_rad=0.5)


def _kick_state(k):
    return (k.phi_deg, k.speed_dps, k.motor_deg, k.stalled)


def test_n_steps_at_once_are_n_steps_to_the_bit():
    """The world takes a call's substeps in one step(n) where nothing reads the part in between."""
    one = BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15, motor_full_a=0.6)
    many = BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15, motor_full_a=0.6)
    for duties, n in (((0, 90, -20), 5), ((37, 90, 0), 5), ((-100, 0, 40), 3), ((5, 90, 0), 7)):
        for _ in range(n):
            one.step(duties, 0.002)
        many.step(duties, 0.002, n)
        assert (many.charge_ah, many.v_p, many.voltage_v) == (one.charge_ah, one.v_p, one.voltage_v)
    k1, kn = _kickstand(), _kickstand()
    # down onto the ground (stalling), up past the stop, then held: every path of the step
    for duty, n in ((-20, 300), (100, 40), (100, 200), (0, 50), (-30, 60), (0, 5)):
        for _ in range(n):
            k1.step(duty, 0.002)
        kn.step(duty, 0.002, n)
        assert _kick_state(kn) == _kick_state(k1)


def test_the_kickstand_stays_clear_only_when_it_cannot_come_down():
    k = _kickstand()
    assert not k.stays_clear(0)                  # standing on its foot
    while k.phi_deg < 15.0:
        k.step(40, 0.002)
    assert k.stays_clear(40) and k.stays_clear(0)
    assert not k.stays_clear(-1)                 # a duty down: it may touch the ground within the steps
    k.step(0, 0.002, 500)                        # held: its speed decays, it never comes down
    assert k.stays_clear(0) and k.support == 0.0
    k.step(-40, 0.002)
    assert k.speed_dps < 0.0 and not k.stays_clear(0)   # turning down: the support may come back


def test_the_kickstand_stays_put_clear_or_pressed_at_rest_on_the_ground():
    """Where ``stays_put`` says so, the world steps the stand once for a call's substeps and asks its
    lean torque on each: the support must then not change over any number of steps at that duty."""
    k = _kickstand()
    assert not k.stays_put(-20) and not k.stays_put(0)     # 4 deg above the ground: it moves
    for _ in range(200):
        k.step(-20, 0.002)
    assert k.phi_deg == 0.0 and k.speed_dps == 0.0 and k.support == 1.0
    assert k.stays_put(-20) and k.stays_put(-100) and k.stays_put(0)
    assert not k.stays_put(1)                                # a duty up lifts it
    for duty in (-20, -100, 0):
        before = _kick_state(k)[:3]
        for _ in range(1000):
            k.step(duty, 0.002)
            assert _kick_state(k)[:3] == before and k.support == 1.0
    k.step(30, 0.002)
    assert k.phi_deg > 0.0 and not k.stays_put(-20)          # off the ground, moving: per substep
    while k.phi_deg < 15.0:
        k.step(40, 0.002)
    assert k.stays_put(0) == k.stays_clear(0) == True       # noqa: E712 (clear: the other case)


def _lag_step(w0, target, dt, lag):
    """One step of ``lag dw/dt = target - w`` integrated exactly (the drive's and the kickstand's
    docstrings): the rate after it and the integral of the rate over it, in their modules' order."""
    decay = math.exp(-dt / lag)
    return target + (w0 - target) * decay, target * dt + (w0 - target) * lag * (1.0 - decay)


def test_a_drive_rolling_n_steps_adds_each_steps_distance_in_turn():
    """``roll`` (the world's runs of substeps): each step the lag's exact step, its distance added to
    the distance it is given in turn, to the bit; up a ramp, at the table's speed and lying down."""
    drive = DriveMotor(TABLE_PCT, TABLE_MPS, wheel_radius_m=0.041, lag_s=0.3)
    v, wheel, travelled = 0.0, 0.0, 1.25
    for duty, n, rolling in ((90, 7, True), (90, 3000, True), (90, 4, True), (60, 5, False), (0, 1, True)):
        target = table_speed_mps(duty, TABLE_PCT, TABLE_MPS)
        expected = travelled
        for _ in range(n):
            v, distance = _lag_step(v, target, 0.002, 0.3)
            wheel += distance / 0.041
            expected += distance if rolling else 0.0
        travelled = drive.roll(duty, 0.002, n, travelled, rolling)
        assert (travelled, drive.speed_mps, drive.wheel_rad) == (expected, v, wheel)
    assert drive.step(90, 0.002, rolling=False) == 0.0


def test_a_coasting_kickstand_steps_as_its_lag_does_to_the_bit():
    """Raised, then no duty for 60 s: its speed decays to a subnormal float that the decay rounds to
    itself, and the angle, at its float, stops moving long before (``step``'s short loop there); every
    float as the model's own steps."""
    k = _kickstand()
    for _ in range(100):
        k.step(40, 0.002)
    w, phi, motor = k.speed_dps, k.phi_deg, k.motor_deg
    frozen = settled = 0            # steps with the angle unmoved while the speed moves; with neither moving
    for i in range(9000):                      # 60 s of 2-ms steps, in calls of 1, 4 and 5 (a tick's)
        n = (1, 4, 5)[i % 3]
        for _ in range(n):
            w0 = w
            w, dphi = _lag_step(w, 10.2 * 0, 0.002, 0.05)
            frozen += phi + dphi == phi and w != w0
            settled += phi + dphi == phi and w == w0
            motor += (phi + dphi) - phi
            phi += dphi
        k.step(0, 0.002, n)
        assert _kick_state(k) == (phi, w, motor, False)
    assert 15.0 < phi < 110.0 and 0.0 < w < 1e-300 and frozen > 10000 and settled > 1000


def test_a_kickstand_pressed_on_the_ground_at_rest_stays_there_to_the_bit():
    """Pressed down at rest (the calibration's stand; ``step``'s short way there): every step the lag's
    exact step from 0 deg and 0 deg/s turns the foot into the ground, and the stall holds it at 0 and 0
    again; the encoder keeps its count (plus 0.0); the first step up leaves."""
    k = _kickstand()
    while not k.stalled:
        k.step(-20, 0.002)
    motor = k.motor_deg
    for n in (1, 4, 5, 300):
        w, dphi = _lag_step(0.0, 10.2 * -20, 0.002, 0.05)
        assert dphi < 0.0 and w < 0.0               # the model's step: into the ground, stalled by the ground
        k.step(-20, 0.002, n)
        assert _kick_state(k) == (0.0, 0.0, motor + 0.0, True) and k.support == 1.0
    k.step(20, 0.002)
    assert k.phi_deg > 0.0 and not k.stalled


def test_held_noise_floats_are_its_values_however_it_is_read(monkeypatch):
    """floats() takes the block's next row without _seek (twice a tick in a ride) and value() makes the
    row's array only when asked: the same numbers as value() at every read, across blocks, skipped
    samples and blocks, repeated reads, at the world's grid times; _seek is called only where a read leaves
    the block drawn; a read before the current sample raises as _seek does."""
    seeks = []
    seek = HeldNoise._seek
    monkeypatch.setattr(HeldNoise, "_seek", lambda self, t: seeks.append(t) or seek(self, t))
    for channels, at in ((1, lambda k: 0.01 * k + 0.002), (2, lambda k: 0.01 * k + 0.002),
                         (1, lambda k: (5 * k) * 0.002)):       # (the world's grid: sample starts, to rounding)
        a = HeldNoise(np.random.default_rng(5), 1.0, 0.01, channels)
        b = HeldNoise(np.random.default_rng(5), 1.0, 0.01, channels)
        k, reads = 0, 0
        for step in [1] * 300 + [3, 0, 200, 1, 1, 0, 129, 1, 500] + [1] * 200:
            k += step
            t = at(k)
            seeks.clear()
            assert a.floats(t) == tuple(b.value(t).tolist())
            assert all(type(f) is float for f in a.floats(t))
            reads += 1
            assert len(seeks) == 1 + (k // 128 != (k - step) // 128 or reads == 1)   # b's, and a's off the block
        assert a.value(t).tolist() == b.value(t).tolist()
        with pytest.raises(ValueError, match="before its current sample"):
            a.floats(t - 0.0105)
    quiet = HeldNoise(np.random.default_rng(5), 0.0, 0.01)
    assert [quiet.floats(0.01 * k) for k in range(3)] == [(0.0,)] * 3 and quiet.value(0.02).tolist() == [0.0]


def test_a_battery_keeps_the_load_of_each_duty_triple(monkeypatch):
    """step() takes a triple's load from those it has seen (the steer's duty changes most ticks): load_a
    once per triple, the same floats as load_a every time (ints, or floats equal to them)."""
    fresh = BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15, motor_full_a=0.6)
    kept = BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15, motor_full_a=0.6)
    asked = []
    load_a = BatteryPack.load_a
    monkeypatch.setattr(kept, "load_a", lambda duties: asked.append(duties) or load_a(kept, duties))
    rng = np.random.default_rng(2)
    triples = [(int(s), 90, 0) for s in rng.integers(-100, 101, 40)] + [(7.0, 90.0, -0.0), (-3, 0, 20)]
    for duties in triples * 5:
        fresh._duties = None                        # load_a afresh every step: no load kept
        fresh._loads.clear()
        fresh.step(duties, 0.002, 3)
        kept.step(duties, 0.002, 3)
        assert kept.current_a == 0.15 + 0.6 * sum(abs(d) for d in duties) / 100.0     # the model's load
        assert (kept.current_a, kept.charge_ah, kept.v_p, kept.voltage_v) == (
            fresh.current_a, fresh.charge_ah, fresh.v_p, fresh.voltage_v)
    assert sorted(set(asked), key=str) == sorted(set(triples), key=str) and len(asked) == len(set(triples))


def test_a_drive_at_a_fixed_point_of_its_lag_rolls_the_short_way():
    """At a speed its lag's step gives again (the table's speed reached, or at rest), ``roll`` adds the
    one step's distance n times (a loop of two sums): the floats of n steps, a zero's sign included; off
    a fixed point (the ramp) the full loop."""
    import sys

    def lines_of(call):
        lines = []

        def trace(frame, event, arg):
            if frame.f_code is DriveMotor.roll.__code__ and event == "line":
                lines.append(frame.f_lineno)
            return trace
        sys.settrace(trace)
        try:
            return call(), len(lines)
        finally:
            sys.settrace(None)

    for duty, start in ((90, None), (0, 0.0), (0, -0.0), (-90, None)):
        one = DriveMotor(TABLE_PCT, TABLE_MPS, wheel_radius_m=0.041, lag_s=0.3)
        many = DriveMotor(TABLE_PCT, TABLE_MPS, wheel_radius_m=0.041, lag_s=0.3)
        if start is None:
            one.roll(duty, 0.002, 20000, 0.0)
            many.roll(duty, 0.002, 20000, 0.0)
        else:
            one.speed_mps = many.speed_mps = start
        assert one.speeds_ahead(duty, 0.002, 1)[0] == one.speed_mps      # a fixed point
        for rolling in (True, False):
            expected = 2.5
            for _ in range(500):
                expected += one.step(duty, 0.002, rolling)
            travelled, lines = lines_of(lambda: many.roll(duty, 0.002, 500, 2.5, rolling))
            assert (travelled, many.speed_mps, many.wheel_rad) == (expected, one.speed_mps, one.wheel_rad)
            assert math.copysign(1.0, many.speed_mps) == math.copysign(1.0, one.speed_mps)
            assert lines < 4 * 500
    ramp = DriveMotor(TABLE_PCT, TABLE_MPS, wheel_radius_m=0.041, lag_s=0.3)
    _, lines = lines_of(lambda: ramp.roll(90, 0.002, 500, 0.0))
    assert lines > 5 * 500


def _quantised_reference(x, step):
    """sensors.quantise as it was written before its fast path (the reference)."""
    n = math.floor(abs(x) / step + 0.5)
    return math.copysign(n * step, x) if n else 0.0


def test_the_reads_at_a_step_of_one_are_quantise_s_ints(monkeypatch):
    """encoder_deg and gyro_dps at a resolution of 1 (every shipped bike's) round without quantise's calls:
    the same ints as quantise of math.degrees (DEG_PER_RAD is its factor to the bit) on random angles of
    every scale, halves and their neighbours, zeros, the gyro's clamp; NaN and inf raise as floor does.
    Another resolution takes quantise."""
    rng = np.random.default_rng(11)
    xs = list(rng.standard_normal(20000) * 10.0 ** rng.uniform(-8, 3, 20000)) + [0.0, -0.0, 1e300, -1e300, 5e-324]
    halves = [math.nextafter(k + 0.5, d) for k in range(-600, 600) for d in (-math.inf, 0.0, math.inf)]
    halves += [k + 0.5 for k in range(-600, 600)]
    for x in xs:
        assert x * sensors.DEG_PER_RAD == math.degrees(x)
    calls = []
    quantise = sensors.quantise
    monkeypatch.setattr(sensors, "quantise", lambda x, step=1.0: calls.append(step) or quantise(x, step))
    for x in xs + [d / sensors.DEG_PER_RAD for d in halves]:
        deg = math.degrees(x)
        assert sensors.encoder_deg(x) == int(_quantised_reference(deg, 1.0))
        assert sensors.gyro_dps(x, 0.001) == int(max(-440, min(440, _quantised_reference(math.degrees(x + 0.001), 1.0))))
    assert calls == []
    for d in halves:            # the rounding itself, at the halves (degrees in, as DEG_PER_RAD gives them)
        assert sensors.encoder_deg(d / sensors.DEG_PER_RAD) == int(_quantised_reference((d / sensors.DEG_PER_RAD)
                                                                                        * sensors.DEG_PER_RAD, 1.0))
    for bad, error in ((math.nan, ValueError), (math.inf, OverflowError), (-math.inf, OverflowError)):
        with pytest.raises(error):
            sensors.encoder_deg(bad)
        with pytest.raises(error):
            sensors.gyro_dps(bad)
    assert sensors.encoder_deg(math.radians(12.6), 2.0) == 12 and sensors.gyro_dps(0.1, 0.0, 0.5) == 5
    assert calls == [2.0, 0.5]


def test_put_support_is_stays_put_and_the_support_it_keeps():
    """The world's one look a call (Kickstand.put_support): None where the stand moves, else the support,
    which the steps leave as it is; stays_put and stays_clear as they were. On the ground, lifting, clear,
    coming down."""
    k = _kickstand()
    states = [(0.0, -5.0), (0.0, 5.0), (0.0, 0.0), (-0.0, -0.0), (k.release_deg, -1e-3), (k.release_deg, 0.0),
              (k.release_deg - 1e-9, 0.0), (k.hold_deg, 0.0), (1e-300, 0.0)]
    for duty, n in ((-20, 300), (0, 10), (40, 200), (0, 2000), (-40, 100), (-20, 400), (20, 3), (None, len(states))):
        for _ in range(n):
            if duty is None:                        # states no run of steps above passes through
                k.phi_deg, k.speed_dps = states.pop()
            for d in (-20, 0, 20):
                put = k.put_support(d)
                # the two cases as stays_put and stays_clear were written before put_support
                clear = k.phi_deg >= k.release_deg and d >= 0 and k.speed_dps >= 0.0
                pressed = k.phi_deg == 0.0 and k.speed_dps == 0.0 and d <= 0
                assert (put is not None) == k.stays_put(d) == (clear or pressed)
                assert (put == 0.0) == k.stays_clear(d) == clear
                if put is not None:
                    assert put == k.support
                    after = _kickstand()
                    after.__dict__.update(k.__dict__)
                    after.step(d, 0.002, 50)
                    assert after.support == put
            if duty is not None:
                k.step(duty, 0.002)


def test_a_coasting_kickstand_holds_its_speed_s_steps_back_until_read(monkeypatch):
    """step's short way holds the coast's speed steps back (Kickstand._settle takes them when the speed is
    read or another kind of step comes): 60 s of a tick's calls unread, then read, are the model's own
    floats; so is a duty down, a duty up, an angle or a speed set from outside between; while it coasts
    on at one duty no step settles (every call a tick after the first pays only the count)."""
    settled = []
    settle = Kickstand._settle
    monkeypatch.setattr(Kickstand, "_settle", lambda self: settled.append(self._coast) or settle(self))
    for then in ("read", "down", "up", "angle", "speed", "none"):
        k = _kickstand()
        for _ in range(100):
            k.step(40, 0.002)
        w, phi, motor = k.speed_dps, k.phi_deg, k.motor_deg
        settled.clear()
        for i in range(9000):
            n = (1, 4, 5)[i % 3]
            for _ in range(n):
                w, dphi = _lag_step(w, 0.0, 0.002, 0.05)
                motor += (phi + dphi) - phi
                phi += dphi
            k.step(0, 0.002, n)
        assert settled == [] and (k.phi_deg, k.motor_deg, k.stalled) == (phi, motor, False)
        held = k._coast
        assert held > 20000                         # the steps since the angle froze, all held back
        if then == "read":
            assert k.speed_dps == w and settled == [held]
        elif then in ("down", "up"):
            duty = -40 if then == "down" else 40
            ref = _kickstand()
            ref.__dict__.update(k.__dict__)
            ref._coast, ref._speed = 0, w           # the model's speed at that point, its steps all taken
            k.step(duty, 0.002, 3)
            ref.step(duty, 0.002, 3)
            assert _kick_state(k) == _kick_state(ref) and settled == [held]
        elif then == "angle":
            k.phi_deg = 20.0
            k.step(0, 0.002, 2)
            assert settled[0] == held and k.phi_deg == 20.0 and k.speed_dps == w     # (w: its fixed point)
        elif then == "speed":
            k.speed_dps = 7.0
            assert k.speed_dps == 7.0 and settled == []
        assert 0.0 < w < 1e-300


def test_a_battery_s_two_legs_in_one_call_are_the_two_calls():
    """step(duties, dt, n, then=(duties2, m)) (a tick's steps before and after its steer write, when no
    effect reads the voltage between): the floats of the two calls, zero steps in the first leg too."""
    def pack():
        return BatteryPack(7.9, r0_ohm=0.25, rp_ohm=0.15, tau_p_s=20.0, drop_v_per_ah=0.4, idle_a=0.15,
                           motor_full_a=0.6)
    one, two = pack(), pack()
    for first, n, second, m in (((0, 90, -20), 1, (13, 90, -20), 4), ((13, 90, 0), 0, (-40, 90, 0), 5),
                                ((5, 0, 0), 3, (5, 0, 0), 2), ((-7, 60, 0), 4, (100, 60, 0), 1)):
        one.step(first, 0.002, n)
        one.step(second, 0.002, m)
        two.step(first, 0.002, n, (second, m))
        assert (two.current_a, two.charge_ah, two.v_p, two.voltage_v) == (
            one.current_a, one.charge_ah, one.v_p, one.voltage_v)


def test_the_held_back_coast_settles_as_the_lag_s_steps():
    """Kickstand._settle: the lag's steps, the shorter product w * decay where the target is +0.0 and
    w > 0; from every kind of speed (zeros of both signs, subnormals, large) and both zero targets."""
    rng = np.random.default_rng(4)
    speeds = [0.0, -0.0, 5e-324, 6e-323, 1e-310, 3.0, 1e6] + list(10.0 ** rng.uniform(-320, 3, 200))
    for target in (0.0, -0.0):
        for w0 in speeds:
            for n in (1, 7, 40000):
                decay = math.exp(-0.002 / 0.05)
                w = w0
                for _ in range(n):
                    w = target + (w - target) * decay
                k = _kickstand()
                k._speed, k._coast, k._coast_at = w0, n, (target, decay, 20.0)
                assert k.speed_dps == w and math.copysign(1.0, k.speed_dps) == math.copysign(1.0, w)
