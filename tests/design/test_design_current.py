"""The current-estimate design (``ev3bike design --current-estimate``, ``controller.kind: lqr_current``).

Its filter gain against the design's own predictor gain, its loop (``schedule.observer_loop`` with ``M``,
what the stability check, ``envelope.py`` and the margins' eigenvalues use) against the law written out
one step at a time, and ``envelope.noise_figures`` against a long run of that loop: the sensors' noise
of a tick now reaches the duty of the same tick.
"""
import dataclasses

import numpy as np
import pytest

from ev3bike.design import envelope
from ev3bike.design.schedule import DesignSettings, design_at, observer_loop
from ev3bike.physics import load_params, state_space
from loop_noise import simulated_duty


@pytest.fixture(scope="module")
def current():
    p = load_params("lego")
    s = DesignSettings.from_params(p, current=True)
    return p, s, design_at(state_space(p, 0.531), s, 0.531)


def test_the_settings_name_the_law_and_take_the_current_designs_weights(current):
    p, s, d = current
    assert s.kind == "lqr_current" and s.current_estimate
    assert s.Q[0, 0] == p.design.current_design["Q"][0, 0] != DesignSettings.from_params(p).Q[0, 0]
    assert s.duty_change_weight == p.design.current_design["duty_change_weight"]
    assert d.M.shape == (4, 2) and DesignSettings.from_params(p).kind == "lqr_delay"


def test_the_filter_gain_is_the_one_the_predictor_gain_is_made_of(current):
    # the thesis's predictor gain L = Ad P C' (C P C' + Rn)^-1 (docs/design.md, step 3) is Ad times M:
    # the current estimate corrects the same prediction with the same weights, a tick sooner
    _, _, d = current
    assert np.allclose(d.Ad @ d.M, d.L, rtol=1e-9, atol=1e-12)


def test_the_loop_is_the_law_written_out_one_step(current):
    _, _, d = current
    Ad, Bd, Bp = envelope.true_plant(d, gain=0.6, latency_s=0.005)
    T = observer_loop((Ad, Bd, Bp), (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L), d.C, d.M)
    rng = np.random.RandomState(5)
    x, xh, p = rng.normal(size=4), rng.normal(size=4), rng.normal(size=1)
    # the law as the brick runs it: read, correct, command, then predict
    y = d.C @ x
    u = float(-(d.K @ (xh + d.M @ (y - d.C @ xh)))[0] - d.K_u[0] * p[0])
    x_next = Ad @ x + Bd.ravel() * u + Bp.ravel() * p[0]
    xh_next = d.Ad @ xh + d.Bd.ravel() * u + np.ravel(d.Bd_prev) * p[0] + d.L @ (y - d.C @ xh)
    assert np.allclose(T @ np.concatenate([x, p, xh]), np.concatenate([x_next, [u], xh_next]), rtol=1e-12,
                       atol=1e-12)
    # without the correction it is lqr_delay's loop
    T0 = observer_loop((Ad, Bd, Bp), (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L), d.C)
    assert np.allclose(envelope.loop_on(dataclasses.replace(d, M=None), (Ad, Bd, Bp))[0], T0)
    assert not np.allclose(T, T0)


def test_the_noise_figures_are_the_loops_own_long_run(current):
    p, _, d = current
    W, V = envelope.simulated_bike_noise(p)
    f = envelope.noise_figures(d, W, V, latency_s=0.002)
    u = simulated_duty(d, W, V, seed=2)
    assert np.sqrt(np.mean(u ** 2)) == pytest.approx(f.duty_rms, rel=0.05)
    assert np.mean(u[1:] * u[:-1] < 0) == pytest.approx(f.sign_change_share, abs=0.01)
    # the correction moves the weak-motor end of the band below the goal's 0.4 (docs/design.md, "Session 6")
    assert envelope.gain_band(d)[0] < 0.4 < envelope.gain_band(dataclasses.replace(d, M=None))[0]
