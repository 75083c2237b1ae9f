"""Nominal rides from a simulated bike that differs from ours where no effect of the library does.

The lab is judged on rides from simulators it does not know: the replays that judge a log must take
what is a property of the ride (its sensors' noise, its disturbances) from the log, not from our own
generator or the bike file. The rides are ``benchmarks/lab_worlds.py``'s variants (its output, with
every variant, is in docs/lab.md, "Rides from another simulator").
"""
import math

import numpy as np
import pytest

from ev3bike.lab.replay import gyro_noise, quantised_variance
from ev3bike.logs import RideLog
from ev3bike.physics.params import load_params

from benchmark_modules import load

worlds = load("lab_worlds")


def _calibration_log(readings_dps):
    """A log of a calibration only: the gyro's readings on the kickstand (steer and drive motors off)."""
    n = len(readings_dps)
    columns = {"tick": np.arange(n), "t_us": np.arange(n) * 10000, "phase": np.array(["calibrate"] * n),
               "kick_up": np.zeros(n, dtype=int), "steer_cut": np.zeros(n, dtype=int),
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
    est, hold = gyro_noise(_calibration_log(np.round(0.31 + sd_dps * rng.standard_normal(300))), p)
    assert math.degrees(est) == pytest.approx(sd_dps, rel=0.25)
    assert hold == 1.0
    # held 3 ticks (the thesis's 30-ms noise block): lag-1 correlation 2/3, a hold of ~3 ticks
    held = np.repeat(0.31 + sd_dps * rng.standard_normal(100), 3)
    est, hold = gyro_noise(_calibration_log(np.round(held)), p)
    assert 2.0 <= hold <= 4.5
    # no calibration (a log cut before it): the bike file's
    assert gyro_noise(_calibration_log(np.zeros(10)), p) == (math.sqrt(p.sensors.gyro_variance), 1.0)


def test_readings_in_two_steps_give_the_noise_that_reproduces_them():
    # 0.2 deg/s about 0.31: the readings are 0 or 1, whose one share does not tell the offset from the
    # noise; the estimate is the noise that gives the readings' variance about their mean (the offset the
    # brick calibrates to, and the replays ride with): 0.30 deg/s here, not the 0.2 that made them
    rng = np.random.default_rng(2)
    g = np.round(0.31 + 0.2 * rng.standard_normal(300))
    assert set(g.tolist()) == {0.0, 1.0}
    est, _ = gyro_noise(_calibration_log(g), load_params("lego"))
    assert quantised_variance(float(np.mean(g)), math.degrees(est), 1.0) == pytest.approx(np.var(g), rel=1e-3)


# Each variant of benchmarks/lab_worlds.py judged here, and why it once failed:
# - the gyro's noise (x2, x0.5, held 30 ms): p = 1.5e-16, 1.7e-7, 4.1e-15 (gyro autocorrelation), each
#   "unexplained", before the replays took the gyro's noise from the log's calibration (replay.gyro_noise);
# - a brick's steer latency: it writes its steer duty 1.3-3.5 ms into the tick and logs when
#   (steer_latency_us); the lab takes it as a known delay of every model (predict.logged_latency_s), in
#   its predictions and replays, as the delayed zero-order hold of a switch inside the tick
#   (predict.LinearPredictor's Bd_prev). Without it a nominal ride at 1 ms was "unexplained" at
#   p = 2.2e-38 (gyro input correlation), at 2 ms at p = 1.2e-50 (the latency fitted as a delay too small
#   to clear the 15 % bar); with it as the duty's tick average, (1 - f) u[k] + f u[k-1], 1 ms passed and
#   2 ms, the simulated bike's default, failed (steer acf, p = 4.2e-5; a strict xfail).
JUDGED = ["gyro noise x2 (sd)", "gyro noise x0.5 (sd)", "gyro noise held 30 ms",
          "steer latency 1 ms", "steer latency 2 ms", "steer latency 3 ms", "steer latency 5 ms",
          "steer latency 9 ms"]


def _judged(ride_dir, name):
    (world, gyro), = [(w, g) for n, w, g in worlds.VARIANTS if n == name]
    return worlds.judge(worlds.ride(ride_dir, world, gyro, 11, 40.0, 0.1))


@pytest.mark.slow
@pytest.mark.parametrize("name", JUDGED)
def test_a_nominal_ride_from_another_world_raises_no_finding(ride_dir, name):
    ps, d = _judged(ride_dir, name)
    assert min(p for _, _, p in ps) >= 1e-3, ps
    assert d.best is None and d.unexplained is None, d.summary()


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "the replays' torque noise is one scale on both torques, matched on the gyro's one-step error variance "
    "by one linear correction after a pilot: 1.87 on this ride where 2.3 matches (the log's variance 11 % "
    "above the replays'), and the steer autocorrelation fails at p = 6e-11 (p = 0.013 at 2.3). A second "
    "correction along the secant matched it but moved the split between sensor and process noise on "
    "other rides (gyro noise x0.5: p = 1.3e-6): not kept"))
def test_a_nominal_ride_with_three_times_the_torque_noise_raises_no_finding(ride_dir):
    ps, d = _judged(ride_dir, "torque noise power x3")
    assert min(p for _, _, p in ps) >= 1e-3, ps
    assert d.best is None and d.unexplained is None, d.summary()


@pytest.mark.slow
def test_a_delay_beyond_the_logged_latency_is_found(ride_dir):
    from ev3bike.testing import rides as ridegen
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    # on a ride at the simulated bike's (and the design's) 2-ms latency
    log = read_log(ridegen.runtime_ride(ride_dir, ("delay:delay_s=0.02",), seed=3, duration_s=40.0, amplitude=0.1,
                                        world=("steer_latency_s=0.002",)))
    assert np.median(log["steer_latency_us"][log.free_mask()]) == 2000
    d = diagnose(log, nominal_model())
    assert d.best is not None and d.best.name == "delay", d.summary()
    assert d.best.value == pytest.approx(0.02, rel=0.25), d.summary()
