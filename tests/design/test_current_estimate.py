"""``benchmarks/current_estimate.py``: the current-estimate loop the experiment's figures come from.

The rides themselves take a minute (docs/design.md, "Session 6", names the command); these check the
loop matrix against the law written out one step at a time, against the brick's loop when the
correction is off, the filter gain against the design's own predictor gain, and the loop's noise
figures against a long run of the loop itself.
"""
import importlib.util
import os

import numpy as np
import pytest

from ev3bike.design import envelope
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.physics import load_params, state_space

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# by path, not on sys.path: benchmarks/control.py there would hide python-control from the other tests
_spec = importlib.util.spec_from_file_location("ev3bike_benchmark_current_estimate",
                                               os.path.join(REPO, "benchmarks", "current_estimate.py"))
current = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(current)


@pytest.fixture(scope="module")
def default_design():
    p = load_params("lego")
    s = DesignSettings.from_params(p)
    return p, s, design_at(state_space(p, 0.531), s, 0.531)


def test_the_filter_gain_is_the_one_the_designs_predictor_gain_is_made_of(default_design):
    # the thesis's predictor gain L = Ad P C' (C P C' + Rn)^-1 (docs/design.md, step 3) is Ad times the
    # filter gain M: the current estimate corrects the same prediction with the same weights, a tick sooner
    _, s, d = default_design
    M = current.filter_gain(d, s.Rn)
    assert np.allclose(d.Ad @ M, d.L, rtol=1e-9, atol=1e-12)


def test_without_the_correction_it_is_the_bricks_loop(default_design):
    _, _, d = default_design
    plant = envelope.true_plant(d, gain=0.7, latency_s=0.012)
    T, _, h = current.current_loop(d, np.zeros((4, 2)), plant)
    M_brick, h_brick = envelope.loop_on(d, plant)
    assert h == h_brick and np.allclose(T, M_brick, atol=1e-14)


def test_the_loop_matrix_is_the_law_written_out_one_step(default_design):
    _, s, d = default_design
    M = current.filter_gain(d, s.Rn)
    Ad, Bd, Bp = envelope.true_plant(d, gain=0.6, latency_s=0.005)
    T, Bw, h = current.current_loop(d, M, (Ad, Bd, Bp))
    rng = np.random.RandomState(5)
    x, xh, w, v = rng.normal(size=4), rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
    p = rng.normal(size=h)
    # the law as the brick would run it: read, correct, command, then predict
    y = d.C @ x + v
    xc = xh + M @ (y - d.C @ xh)
    u = float(-(d.K @ xc)[0] - np.dot(np.atleast_1d(d.K_u), p))
    x_next = Ad @ x + Bd.ravel() * u + Bp.reshape(4, -1) @ p + d.Gd @ w
    xh_next = d.Ad @ xh + d.Bd.ravel() * u + np.asarray(d.Bd_prev).reshape(4, -1) @ p + d.L @ (y - d.C @ xh)
    want = np.concatenate([x_next, [u], xh_next])
    got = T @ np.concatenate([x, p, xh]) + Bw @ np.concatenate([w, v])
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


def test_the_noise_figures_are_the_loops_own_long_run(default_design):
    p, s, d = default_design
    W, V = envelope.simulated_bike_noise(p)
    M = current.filter_gain(d, s.Rn)
    f = current.analytic(d, M, W, V)
    T, Bw, h = current.current_loop(d, M, envelope.true_plant(d, 1.0, 0.002))
    rng = np.random.RandomState(2)
    n = 60000
    noise = rng.normal(size=(n, 4)) * np.sqrt(np.concatenate([np.diag(W), np.diag(V)]))
    z, u = np.zeros(T.shape[0]), np.empty(n)
    for k in range(n):
        u[k] = T[4] @ z + Bw[4] @ noise[k]      # the duty of tick k
        z = T @ z + Bw @ noise[k]
    u = u[2000:]
    assert np.sqrt(np.mean(u ** 2)) == pytest.approx(f["duty_rms_2ms"], rel=0.05)
    assert np.mean(u[1:] * u[:-1] < 0) == pytest.approx(f["sign_2ms"], abs=0.01)
    # and the correction does what the docs say it does for the default's own gains
    brick = current.analytic(d, np.zeros((4, 2)), W, V)
    assert f["gain_low"] < 0.40 < brick["gain_low"] and f["lean_rms_deg_2ms"] < 0.9 * brick["lean_rms_deg_2ms"]
