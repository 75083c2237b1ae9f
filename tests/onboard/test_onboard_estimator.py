"""The Kalman predictor against filterpy's KalmanFilter, and the gain schedule's interpolation."""
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from onboard_helpers import DEFAULT_GAINS
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.estimator import KalmanPredictor
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.schedule import at_speed, sheets


def _measurements(n, seed=3):
    rng = np.random.default_rng(seed)
    steer = np.cumsum(rng.normal(0, 0.002, n))             # rad
    gyro = 0.05 * np.sin(np.arange(n) * 0.07) + rng.normal(0, 0.007, n)   # rad/s
    u = np.clip(rng.normal(0, 0.3, n), -1, 1)
    return steer, gyro, u


def test_predictor_matches_filterpy_with_the_same_fixed_gain(gains_file):
    """Oracle: filterpy's KalmanFilter with F = Ad, B = Bd, H = C and a fixed gain.

    filterpy's steady-state pair does x <- x + Kf (z - H x) then x <- F x + B u,
    so x[k+1|k] = Ad x + Ad Kf (y - C x) + Bd u: the predictor gain is L = Ad Kf,
    i.e. Kf = Ad^-1 L. Matrices: the thesis script's output at 0.531 m/s
    (tests/data/thesis/reference-corrected.json), loaded through the gains loader.
    """
    g = load_gains(gains_file())
    e = g.schedule[0]
    Ad, Bd, L, C = (np.array(e.Ad), np.array(e.Bd).reshape(4, 1), np.array(e.L),
                    np.array(g.output_matrix))
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=1)
    kf.F, kf.B, kf.H = Ad, Bd, C
    kf.x = np.zeros((4, 1))
    kf.K = np.linalg.solve(Ad, L)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=e.speed_mps)
    steer, gyro, u = _measurements(500)
    worst = 0.0
    for k in range(500):
        worst = max(worst, float(np.max(np.abs(np.array(est.x) - kf.x.ravel()))))
        est.update(float(u[k]), float(steer[k]), float(gyro[k]))
        kf.update_steadystate(np.array([[steer[k]], [gyro[k]]]))
        kf.predict_steadystate(u=np.array([[u[k]]]))
    assert worst < 1e-9
    assert np.max(np.abs(kf.x)) > 1e-3      # the sequence did move the state


def test_predictor_equation_by_hand(gains_file):
    g = load_gains(gains_file())
    e = g.schedule[0]
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=e.speed_mps)
    est.x = [0.01, -0.02, 0.3, -0.4]
    x = np.array(est.x)
    y = np.array([0.015, -0.2])
    expected = np.array(e.Ad) @ x + np.array(e.Bd) * 0.25 + np.array(e.L) @ (y - np.array(g.output_matrix) @ x)
    assert est.update(0.25, 0.015, -0.2) == pytest.approx(list(expected), rel=1e-12, abs=1e-15)


def test_schedule_interpolates_linearly_and_clamps():
    """The one interpolation (``at_speed``, which the laws' ``command_at`` / ``predictor_at`` call), and
    the gain the tick's controller holds after ``set_speed``: midway between two entries their mean,
    beyond the ends the end entry's own objects."""
    g = load_gains(DEFAULT_GAINS)
    # one sheet of speeds: the file's, or (a law scheduled on the measured latency too) its lowest latency's,
    # the one the controller takes before it has measured one
    s = sheets(g.schedule)[1][0] if hasattr(g.schedule[0], "latency_s") else g.schedule
    lo, hi = s[1], s[2]
    mid = 0.5 * (lo.speed_mps + hi.speed_mps)
    Ad, Bd, L = at_speed(s, mid, ("Ad", "Bd", "L"))
    assert Ad[3][1] == pytest.approx(0.5 * (lo.Ad[3][1] + hi.Ad[3][1]))
    assert L[3][0] == pytest.approx(0.5 * (lo.L[3][0] + hi.L[3][0]))
    assert Bd[2] == pytest.approx(0.5 * (lo.Bd[2] + hi.Bd[2]))
    assert at_speed(s, 0.0, ("Ad",))[0] is s[0].Ad and at_speed(s, 5.0, ("L",))[0] is s[-1].L
    ctl = SteerController(g.schedule, 200.0, 1.0, speed_mps=mid, output_matrix=g.output_matrix)
    assert ctl.K[0] == pytest.approx(0.5 * (lo.K[0] + hi.K[0])) and ctl.K[0] not in (lo.K[0], hi.K[0])
    ctl.set_speed(5.0)
    assert ctl.K == s[-1].K


def test_matrices_are_recomputed_only_when_the_speed_changes():
    g = load_gains(DEFAULT_GAINS)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=0.4)
    rows = est.rows
    est.set_speed(0.4)
    assert est.rows is rows
    est.set_speed(0.41)
    assert est.rows is not rows
    ctl = SteerController(g.schedule, 200, 1.0, speed_mps=0.4, output_matrix=g.output_matrix)
    k = ctl.K
    ctl.set_speed(0.4)
    assert ctl.K is k


def test_controller_clips_rounds_and_cuts(gains_file):
    g = load_gains(gains_file())
    K = g.schedule[0].K
    ctl = SteerController(g.schedule, steer_cutoff_deg=200, steer_gear=2.0)
    x = [0.001, 0.0, 0.0, 0.0]
    u, pct, cut = ctl.command(x, 0.0, steer_deg=0)
    assert u == pytest.approx(-K[0] * 0.001) and pct == round(100 * u) and not cut
    u, pct, cut = ctl.command(x, 0.05, steer_deg=0)
    assert u == pytest.approx(-K[0] * 0.001 + 0.05)
    assert ctl.command([1.0, 0, 0, 0], 0.0, 0)[:2] == (1.0, 100)       # K[0] < 0: lean right -> steer right
    assert ctl.command([-1.0, 0, 0, 0], 0.0, 0)[:2] == (-1.0, -100)
    # gear 2: the fork passes 200 deg at 400 motor degrees
    assert ctl.command(x, 0.0, steer_deg=400)[2] is False
    u, pct, cut = ctl.command(x, 0.0, steer_deg=-401)
    assert cut and pct == 0
