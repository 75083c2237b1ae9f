"""Nominal rides from a simulated bike that differs from ours where no effect of the library does.

The lab is judged on rides from simulators it does not know: the replays that judge a log must take
what is a property of the ride (its sensors' noise, its disturbances) from the log, not from our own
generator or the bike file. The rides are ``benchmarks/lab_worlds.py``'s variants (its output, with
every variant, is in docs/lab.md, "Rides from another simulator").
"""
import math

import numpy as np
import pytest

from ev3bike.lab.replay import MAX_HOLD_TICKS, gyro_noise, gyro_offset_dps, quantised_correlation, quantised_variance
from ev3bike.logs import RideLog
from ev3bike.physics.params import load_params

from benchmark_modules import load

worlds = load("lab_worlds")


def _calibration_log(readings_dps, free_from=None):
    """A log of a calibration only: the gyro's readings on the kickstand (steer and drive motors off);
    with ``free_from``, those from that tick on are a free ride's."""
    n = len(readings_dps)
    free = np.arange(n) >= (n if free_from is None else free_from)
    columns = {"tick": np.arange(n), "t_us": np.arange(n) * 10000, "phase": np.where(free, "run", "calibrate"),
               "kick_up": free.astype(int), "steer_cut": np.zeros(n, dtype=int),
               "speed_mmps": np.zeros(n), "battery_mv": np.full(n, 8000), "steer_deg": np.zeros(n),
               "gyro_dps": np.asarray(readings_dps, dtype=float), "steer_pct": np.zeros(n),
               "u_ppm": np.zeros(n), "exc_ppm": np.zeros(n)}
    return RideLog(columns, {}, [], [], source="calibration")


def test_quantised_variance_is_the_readings_variance():
    rng = np.random.default_rng(0)
    for mean, sd in ((0.31, 0.2), (0.31, 0.4), (0.5, 0.3), (-1.2, 1.5)):
        x = np.round(mean + sd * rng.standard_normal(200000))
        assert quantised_variance(mean, sd, 1.0) == pytest.approx(np.var(x), rel=0.02)


@pytest.mark.parametrize("sd_dps", [0.4, 0.8])
def test_the_gyros_noise_is_estimated_from_the_calibration(sd_dps):
    # 300 readings (the runtime's 3 s) of an offset of 0.31 deg/s in white noise, in whole deg/s
    p = load_params("lego")
    rng = np.random.default_rng(int(10 * sd_dps))
    est, holds = gyro_noise(_calibration_log(np.round(0.31 + sd_dps * rng.standard_normal(300))), p)
    assert math.degrees(est) == pytest.approx(sd_dps, rel=0.25)
    assert holds == (1.0, 1.0)
    # held 3 ticks (the thesis's 30-ms noise block): lag-1 correlation 2/3; the range the calibration
    # allows holds 3 ticks, not 1
    held = np.repeat(0.31 + sd_dps * rng.standard_normal(100), 3)
    est, (short, long_) = gyro_noise(_calibration_log(np.round(held)), p)
    assert 1.0 < short <= 3.0 <= long_ <= MAX_HOLD_TICKS
    # no calibration (a log cut before it): the bike file's
    assert gyro_noise(_calibration_log(np.zeros(10)), p) == (math.sqrt(p.sensors.gyro_variance), (1.0, 1.0))


def test_rounding_decorrelates_a_normal_process_as_its_readings_show():
    # jointly normal readings of correlation 0.7 about an offset of 0.24 step, in a noise of 0.37 step
    rng = np.random.default_rng(4)
    x = np.empty(400000)
    x[0] = rng.standard_normal()
    w = rng.standard_normal(len(x))
    for i in range(1, len(x)):
        x[i] = 0.7 * x[i - 1] + math.sqrt(1 - 0.49) * w[i]
    q = np.round(0.24 + 0.37 * x)
    e = q - q.mean()
    got = np.dot(e[:-1], e[1:]) / np.dot(e, e)
    assert quantised_correlation(0.24, 0.37, 1.0, 0.7) == pytest.approx(got, abs=0.01)
    assert got < 0.55                   # rounding took a fifth or more off the correlation
    # a held noise's readings repeat: their correlation is the noise's own (what gyro_noise's short end reads)
    h = np.round(0.24 + 0.37 * np.repeat(rng.standard_normal(100000), 3))
    e = h - h.mean()
    assert np.dot(e[:-1], e[1:]) / np.dot(e, e) == pytest.approx(2.0 / 3.0, abs=0.01)


def test_the_innovations_lagged_covariances_are_the_replays(nominal_ride):
    # innovation_covariances against replays of the nominal model with the gyro's noise held 3 ticks:
    # lags 0-2 of the gyro's one-step errors, with the file's torque noise and without (the sensors' part)
    from ev3bike.lab.predict import logged_latency_s
    from ev3bike.lab.replay import innovation_covariances, innovation_moments, simulate
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    log = read_log(nominal_ride)
    model = nominal_model()
    sd, _ = gyro_noise(log, model.params)         # the replays' gyro noise (the log's calibration's)
    Qn = np.array(model.params.design.Qn, dtype=float)
    for scale in (1.0, 1e-6):
        want = innovation_covariances(model, log.dt_s, logged_latency_s(log), scale * Qn, sd, 3.0, lags=2)[:, 1]
        runs = simulate(log, model, 3, 25.0, seed=5, torque_scale=scale, gyro_hold=3.0)
        got = [innovation_moments(r, model, 2) for r in runs]
        var = np.mean([g[0][1] for g in got])
        acf = np.mean([g[1][:, 1] for g in got], axis=0)
        assert var == pytest.approx(want[0], rel=0.1)
        assert acf == pytest.approx(want[1:] / want[0], abs=0.04)
    # white (a hold of 1) the sensors' part of lag 1 is negative: the filter's gain feeds the noise back
    white = innovation_covariances(model, log.dt_s, logged_latency_s(log), 0 * Qn, sd, 1.0, lags=1)[:, 1]
    assert white[1] < -0.2 * white[0]


def test_readings_in_two_steps_give_the_noise_that_reproduces_them():
    # 0.2 deg/s about 0.31: the readings are 0 or 1, whose one share does not tell the offset from the
    # noise; the estimate is the noise that gives the readings' variance about their mean (the offset the
    # brick calibrates to, and the replays ride with): 0.30 deg/s here, not the 0.2 that made them
    rng = np.random.default_rng(2)
    g = np.round(0.31 + 0.2 * rng.standard_normal(300))
    assert set(g.tolist()) == {0.0, 1.0}
    est, _ = gyro_noise(_calibration_log(g), load_params("lego"))
    assert quantised_variance(float(np.mean(g)), math.degrees(est), 1.0) == pytest.approx(np.var(g), rel=1e-3)


def test_readings_in_two_steps_take_the_offset_from_the_ride():
    # 0.2 deg/s about 0.31 on the kickstand (readings 0 or 1, a mean of ~0.17), then a balanced ride
    # whose lean rate sweeps the readings over many steps: their mean is the offset, and the noise is
    # the one whose quantised mean about it is the calibration's
    rng = np.random.default_rng(3)
    cal = np.round(0.31 + 0.2 * rng.standard_normal(300))
    ride = np.round(0.31 + 2.0 * np.sin(np.arange(4000) * 0.05) + 0.2 * rng.standard_normal(4000))
    log = _calibration_log(np.r_[cal, ride], free_from=300)
    p = load_params("lego")
    assert gyro_offset_dps(log, p) == pytest.approx(0.31, abs=0.03)
    est, holds = gyro_noise(log, p)
    assert math.degrees(est) == pytest.approx(0.2, rel=0.25) and holds == (1.0, 1.0)
    # three steps or more: the calibration's own mean, whatever the ride reads
    cal3 = np.round(0.31 + 0.6 * rng.standard_normal(300))
    log3 = _calibration_log(np.r_[cal3, ride + 1.0], free_from=300)
    assert gyro_offset_dps(log3, p) == pytest.approx(np.mean(cal3))


def test_the_sensors_share_is_the_replays_one_step_error_without_torque_noise(nominal_ride):
    # replays of the nominal model with (nearly) no torque noise: their gyro one-step errors are the
    # sensors' part, which replay.sensor_share gives from the filter's matrices (and which is not the
    # gyro's own variance: what comes back through the filter's gain is a third of it)
    from ev3bike.lab.predict import logged_latency_s
    from ev3bike.lab.replay import innovation_var, sensor_share, simulate
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    log = read_log(nominal_ride)
    model = nominal_model()
    sd, (hold, _) = gyro_noise(log, model.params)
    share = sensor_share(model, log.dt_s, logged_latency_s(log), sd, hold)[1]
    runs = simulate(log, model, 2, 12.0, seed=5, torque_scale=1e-6)
    got = np.mean([innovation_var(r, model)[1] for r in runs])
    assert got == pytest.approx(share, rel=0.15)
    own = sd ** 2 + math.radians(1.0) ** 2 / 12.0
    assert share > 1.3 * own


# Each variant of benchmarks/lab_worlds.py judged here, and why it once failed:
# - the gyro's noise (x2, x0.5): p = 1.5e-16, 1.7e-7 (gyro autocorrelation), each "unexplained", before
#   the replays took the gyro's noise from the log's calibration (replay.gyro_noise); x0.5 reads in two
#   steps, whose offset comes from the ride (replay.gyro_offset_dps: without it, p = 2.2e-4 once the
#   torque noise was matched as below);
# - three times the torque noise's power: the replays' torque noise is matched to the log's on the gyro's
#   one-step errors less the sensors' part (replay.sensor_share). That part was once the sensors' own
#   variance only, which left a third of what comes back through the filter in the "torque" part: this
#   ride was matched at 1.87 times the bike file's where 2.3 reproduces it, and its steer autocorrelation
#   failed at p = 6e-11 (a strict xfail);
# - a brick's steer latency: it writes its steer duty 1.3-3.5 ms into the tick and logs when
#   (steer_latency_us); the lab takes it as a known delay of every model (predict.logged_latency_s), in
#   its predictions and replays, as the delayed zero-order hold of a switch inside the tick
#   (predict.LinearPredictor's Bd_prev). Without it a nominal ride at 1 ms was "unexplained" at
#   p = 2.2e-38 (gyro input correlation), at 2 ms at p = 1.2e-50 (the latency fitted as a delay too small
#   to clear the 15 % bar); with it as the duty's tick average, (1 - f) u[k] + f u[k-1], 1 ms passed and
#   2 ms, the simulated bike's default, failed (steer acf, p = 4.2e-5; a strict xfail). The 2-ms ride is
#   every test ride now (testing/rides.py): test_null.py's nominal rides are it.
JUDGED = ["gyro noise x2 (sd)", "gyro noise x0.5 (sd)", "torque noise power x3",
          "steer latency 1 ms", "steer latency 3 ms", "steer latency 5 ms", "steer latency 9 ms"]


def _judged(ride_dir, name):
    (world, gyro), = [(w, g) for n, w, g in worlds.VARIANTS if n == name]
    return worlds.judge(worlds.ride(ride_dir, world, gyro, 11, 40.0, 0.1))


@pytest.mark.slow
@pytest.mark.parametrize("name", JUDGED)
def test_a_nominal_ride_from_another_world_raises_no_finding(ride_dir, name):
    ps, d = _judged(ride_dir, name)
    assert min(p for _, _, p in ps) >= 1e-3, ps
    assert d.best is None and d.unexplained is None, d.summary()


# The gyro noise held 30 ms (the thesis's Simulink block) was "unexplained" at the 2-ms latency (gyro
# autocorrelation p = 1.1e-4, a strict xfail; 0.0053 at latency 0): its hold, 1 / (1 - r) from the
# calibration's lag-1 autocorrelation r, read 1.9 ticks of the block's 3 (the bike rocking on its stand
# decorrelates the readings), and the replays redrew their noise at random (an AR(1)'s correlations, not
# a block's). Replays at the true 3 ticks passed only as a block (p 0.47; 0.025 redrawn at random; a block
# of 2 or 4 failed, 3.7e-4 and 0.0058). Now the calibration gives a range (replay.gyro_noise) and the
# ride's own one-step errors choose inside it (replay.ride_hold): 2.98, 3.27 and 2.97 ticks on seeds 11-13.
@pytest.mark.slow
def test_a_nominal_ride_with_its_gyro_noise_held_30_ms_raises_no_finding(ride_dir):
    ps, d = _judged(ride_dir, "gyro noise held 30 ms")
    assert min(p for _, _, p in ps) >= 1e-3, ps
    assert d.best is None and d.unexplained is None, d.summary()
