import math

import numpy as np
import pytest

from ev3bike.physics import load_params
from ev3bike.view.motion import decimate_index, envelope, integrate_path, motion_from_ride
from ev3bike.view.ridelog import read_ride

LEGO = load_params("lego")


def test_no_steer_goes_straight_at_the_logged_speed():
    t = np.linspace(0, 10, 1001)
    psi, x, y = integrate_path(t, np.full_like(t, 0.5), np.zeros_like(t), np.zeros_like(t), 0.221, 0.0237,
                               math.radians(30))
    assert np.allclose(psi, 0) and np.allclose(y, 0)
    assert x[-1] == pytest.approx(5.0)


def test_constant_steer_drives_the_kinematic_circle():
    # Steady turn of the linear Whipple bicycle (Meijaard et al. 2007):
    # psi_dot = V delta cos(lambda) / w, so the rear contact runs a circle of
    # radius w / (delta cos lambda), turning right (+y) for delta > 0.
    w, c, lam, delta, v = 0.221, 0.0237, math.radians(30), 0.1, 0.5
    radius = w / (delta * math.cos(lam))
    t_quarter = (math.pi / 2) * radius / v
    t = np.linspace(0, t_quarter, 20001)
    psi, x, y = integrate_path(t, np.full_like(t, v), np.full_like(t, delta), np.zeros_like(t), w, c, lam)
    assert psi[-1] == pytest.approx(math.pi / 2, rel=1e-9)
    assert x[-1] == pytest.approx(radius, rel=1e-6)
    assert y[-1] == pytest.approx(radius, rel=1e-6)


def test_steer_rate_adds_the_trail_term():
    # a steer rate with zero net steer still yaws by c * delta_total * cos(lambda) / w
    t = np.linspace(0, 1, 1001)
    delta = 0.2 * t
    psi, _, _ = integrate_path(t, np.zeros_like(t), delta, np.full_like(t, 0.2), 0.221, 0.0237, math.radians(30))
    assert psi[-1] == pytest.approx(0.0237 * 0.2 * math.cos(math.radians(30)) / 0.221, rel=1e-9)


def test_motion_of_a_log(ride_log):
    ride = read_ride(ride_log)
    m = motion_from_ride(ride, LEGO)
    drive = ride.columns["drive_deg"]
    assert m.rear_spin[-1] == pytest.approx(math.radians(drive[-1] - drive[0]))
    assert m.front_spin[-1] == pytest.approx(m.rear_spin[-1])      # equal wheel radii
    run = ride.phase == "run"
    assert m.kick[ride.columns["kick_up"] == 1] == pytest.approx(math.radians(30))   # 30 deg above kick_zero
    assert np.all(m.kick[ride.phase == "calibrate"] == 0)
    assert m.speed[run].max() == pytest.approx(0.53)
    # the test ride steers right on average: it must curve right, not left
    assert m.y[-1] > 0.05 and m.psi[-1] > 0


def test_envelope_keeps_a_one_sample_spike():
    t = np.arange(60000) * 0.01
    v = np.sin(t)
    v[31234] = 9.0
    te, ve = envelope(t, v, 1500)
    assert len(te) <= 3000
    assert ve.max() == 9.0 and ve.min() == pytest.approx(-1.0, abs=1e-3)
    assert np.all(np.diff(te) >= 0)


def test_decimate_index_bounds():
    idx = decimate_index(60001, 20000)
    assert len(idx) <= 20000 + 1 and idx[0] == 0 and idx[-1] == 60000
    assert decimate_index(10, 20000).tolist() == list(range(10))
