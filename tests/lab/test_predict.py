"""The lab's linear predictor uses the design's discretisation and Kalman predictor.

The oracle is scipy itself (``expm`` of Van Loan's block matrix and
``solve_discrete_are``), independent of ``ev3bike.design.kalman``; and a k-step
prediction is checked against stepping the discrete model by hand.
"""
import math

import numpy as np
import pytest
import scipy.linalg

from ev3bike.physics.model import nominal_model
from ev3bike.lab.predict import LinearPredictor, plant_for
from ev3bike.physics.statespace import speed_polynomial


def test_discretisation_and_filter_match_scipy():
    model = nominal_model()
    dt = 0.01
    lp = LinearPredictor(model, dt)
    p = model.params
    poly = speed_polynomial(p)
    A = poly.A(model.speed_mps)
    BG = np.hstack([poly.B, poly.G])
    n, m = A.shape[0], BG.shape[1]
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = A, BG
    E = scipy.linalg.expm(blk * dt)
    np.testing.assert_allclose(lp.Ad, E[:n, :n], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(lp.Bd, E[:n, n], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(lp.Gd, E[:n, n + 1:], rtol=1e-12, atol=1e-14)
    s = p.sensors
    Rn = np.array(p.design.Rn, dtype=float)
    R = np.diag([max(Rn[0, 0], math.radians(s.encoder_resolution_deg) ** 2 / 12.0),
                 max(Rn[1, 1], math.radians(s.gyro_resolution_dps) ** 2 / 12.0 + s.gyro_variance)])
    Q = lp.Gd @ np.array(p.design.Qn, dtype=float) @ lp.Gd.T + 1e-12 * np.eye(n)
    P = scipy.linalg.solve_discrete_are(lp.Ad.T, lp.C.T, Q, R)
    Lf = P @ lp.C.T @ np.linalg.inv(lp.C @ P @ lp.C.T + R)
    np.testing.assert_allclose(lp.Lf, Lf, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(lp.Kp, lp.Ad @ Lf, rtol=1e-8, atol=1e-10)
    # a stable predictor
    assert np.max(np.abs(np.linalg.eigvals(lp.Ad - lp.Kp @ lp.C))) < 1.0


def test_cached_per_speed():
    model = nominal_model()
    assert plant_for(model, 0.01) is plant_for(model, 0.01)
    slow = nominal_model(speed_mps=0.4)
    assert plant_for(slow, 0.01).speed == pytest.approx(0.4)
    assert not np.allclose(plant_for(slow, 0.01).Ad, plant_for(model, 0.01).Ad)


def test_plant_runs_start_in_whole_blocks(nominal_ride):
    # a model with steer play is predicted by stepping physics.plant.Plant from each start tick;
    # with plant_starts the runs start in every m-th 1-s block only
    from ev3bike.logs import read_log
    from ev3bike.physics.effects import make_effect
    from ev3bike.lab.predict import predict
    log = read_log(nominal_ride)
    model = nominal_model().with_effect(make_effect("backlash", width_rad=0.04))
    full = predict(log, model, (1, 2))
    part = predict(log, model, (1, 2), plant_starts=len(log) // 3)
    assert part.prepared.physics is not None
    have = ~np.isnan(part.yhat[2][:, 0])
    assert 0.2 < np.mean(have) < 0.45                           # about a third of the ticks
    both = have & ~np.isnan(part.yhat[1][:, 0])
    assert np.mean(both) > 0.9 * np.mean(have)                  # whole blocks: both horizons
    # (how close the two are on a ride that has play: tests/lab/test_playfilter.py)
    # the rigid model ignores plant_starts
    rigid = predict(log, nominal_model(), (1, 2), plant_starts=len(log) // 3)
    assert np.mean(~np.isnan(rigid.yhat[2][:, 0])) > 0.9


def test_k_step_prediction_is_the_discrete_model_stepped_by_hand(nominal_ride):
    from ev3bike.logs import read_log
    from ev3bike.lab.predict import predict
    log = read_log(nominal_ride)
    model = nominal_model()
    pred = predict(log, model, (1, 5, 25))
    # the ride's logged steer latency (the simulated bike's 2 ms) splits the duty's input in two
    latency = np.median(log["steer_latency_us"][log.free_mask()]) * 1e-6
    assert latency == pytest.approx(0.002)
    lp = plant_for(model, log.dt_s, latency)
    a, b = log.segments()[0]
    for t in (a + 60, (a + b) // 2, b - 30):
        x = pred.xfilt[t]
        for j in range(1, 26):
            # no duty-path effects: u_eff is u; u[k-1] drives for the latency into tick k
            x = lp.Ad @ x + lp.Bd * log.u[t + j - 1] + lp.Bd_prev * log.u[t + j - 2]
            if j in (1, 5, 25):
                np.testing.assert_allclose(pred.yhat[j][t + j], [x[1], lp.C[1] @ x], rtol=1e-9, atol=1e-12)
                assert pred.lean[j][t + j] == pytest.approx(x[0], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("latency_s", [0.001, 0.002, 0.005, 0.009])
def test_a_logged_latency_is_the_delayed_hold_of_the_simulated_bikes_switch(latency_s):
    # The simulated bike (physics.plant.Plant, as sim.backend steps it) drives a tick with the tick
    # before's duty for the latency, then with the tick's. The lab's plant at that latency
    # (Bd on u[k], Bd_prev on u[k-1]: Astrom & Wittenmark sec. 2.3) steps the same tick; the
    # duty's tick average (effects.late_duty, the form before) does not.
    from ev3bike.physics.effects import late_duty
    from ev3bike.physics.plant import Plant
    model = nominal_model()
    dt = 0.01
    lp = plant_for(model, dt, latency_s)
    assert lp.Bd_prev is not None
    np.testing.assert_allclose(lp.Bd + lp.Bd_prev, plant_for(model, dt).Bd, rtol=1e-9, atol=1e-14)
    plant = Plant(model.params, [])
    rng = np.random.default_rng(1)
    x = rng.standard_normal((50, 4)) * np.array([0.01, 0.05, 0.1, 1.0])
    u, u_before = rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50)
    s = plant.initial_state(x, batch=50)
    s = plant.step(s, u_before, model.speed_mps, latency_s)
    s = plant.step(s, u, model.speed_mps, dt - latency_s)
    truth = s[:, :4]
    exact = x @ lp.Ad.T + np.outer(u, lp.Bd) + np.outer(u_before, lp.Bd_prev)
    average = x @ lp.Ad.T + np.outer(late_duty(u, u_before, latency_s / dt), plant_for(model, dt).Bd)
    err_exact = np.max(np.abs(exact - truth), axis=0)
    err_average = np.max(np.abs(average - truth), axis=0)
    scale = np.max(np.abs(truth - x @ lp.Ad.T), axis=0)      # what the duties move in a tick
    assert np.all(err_exact < 1e-4 * scale), (err_exact, scale)
    assert err_average[3] > 100 * err_exact[3], (err_average, err_exact)


def test_the_friction_over_a_tick_is_the_plants_integrated_finely():
    # A Coulomb friction of 0.006 N m stops the steer in ~3 ms (below its 0.05-rad/s width it is a damping
    # of 0.12 N m s/rad): the lab's tick with it (predict.friction_step, substeps of at most half that time)
    # against the simulator's plant with the friction stepped on 10-us substeps, from states near the
    # stop, at the 2-ms latency: within 5 % of what the friction moves in the tick (3.5 % RMS on the steer
    # rate); the friction held over the whole tick at the tick's first rate (the lab's form before) misses
    # the plant's step by more than a third of it (55 % on the rate).
    from ev3bike.lab.predict import friction_step
    from ev3bike.physics.effects import Coulomb
    from ev3bike.physics.plant import Plant
    model = nominal_model().with_effect(Coulomb(torque_nm=0.006))
    dt, late = 0.01, 0.002
    lp = plant_for(model, dt, late)
    prep = type("Prep", (), {"torque_effects": list(model.effects), "dt": dt, "latency_s": late})()
    fine = Plant(model.params, list(model.effects))
    fine.max_substep_s = 1e-5
    rng = np.random.default_rng(2)
    n = 200
    x = rng.standard_normal((n, 4)) * np.array([0.01, 0.05, 0.05, 0.3])
    u, u_before = rng.uniform(-0.15, 0.15, n), rng.uniform(-0.15, 0.15, n)
    s = fine.initial_state(x, batch=n)
    s = fine.step(s, u_before, model.speed_mps, late)
    truth = fine.step(s, u, model.speed_mps, dt - late, t=late)[:, :4]
    linear = x @ lp.Ad.T + np.outer(u, lp.Bd) + np.outer(u_before, lp.Bd_prev)
    lab = linear + friction_step(prep, lp, x, u, u_before, 0.0)
    held = linear + np.outer(-model.effects[0].friction_nm(x[:, 3]), lp.Gd[:, 1])
    moved = np.sqrt(np.mean((truth - linear) ** 2, axis=0))          # what the friction does in the tick
    err_lab = np.sqrt(np.mean((lab - truth) ** 2, axis=0))
    err_held = np.sqrt(np.mean((held - truth) ** 2, axis=0))
    assert np.all(err_lab < 0.05 * moved), (err_lab, moved)
    assert np.all(err_held > 0.3 * moved), (err_held, moved)


def test_the_mean_friction_is_the_frictions_mean_over_the_rates_uncertainty():
    # E[T tanh((r + sd z) / eps)], z standard normal, by adaptive quadrature (scipy.integrate.quad)
    from scipy.integrate import quad
    from ev3bike.lab.predict import mean_friction
    from ev3bike.physics.effects import Coulomb
    e = Coulomb(torque_nm=0.006)
    sd = 0.08
    at = mean_friction([e], sd)
    rates = np.array([-1.0, -0.1, -0.03, 0.0, 0.01, 0.05, 0.2, 3.0])
    ref = [quad(lambda z, r=r: -e.friction_nm(r + sd * z) * np.exp(-z * z / 2) / np.sqrt(2 * np.pi), -12, 12,
                points=[-r / sd], limit=200)[0] for r in rates]
    np.testing.assert_allclose(at(rates), ref, rtol=0, atol=1e-3 * 0.006)
    # the mean is flatter than the friction at the mean rate (a sign-like friction at an uncertain rate)
    assert abs(at(np.array([0.03]))[0]) < 0.7 * abs(e.friction_nm(0.03))
    np.testing.assert_allclose(mean_friction([e], 0.0)(rates), -e.friction_nm(rates))


def _filtered_states(log, torque_nm):
    from ev3bike.lab.predict import Prepared, estimate_states, log_plant
    from ev3bike.physics.effects import Coulomb
    model = nominal_model().with_effect(Coulomb(torque_nm=torque_nm))
    plant = log_plant(log, model)
    return estimate_states(Prepared(log, model, plant), plant), plant


def test_the_filters_friction_reaches_its_fixed_point_at_the_top_of_the_search(nominal_ride, monkeypatch):
    # The filter's friction passes (predict.estimate_states) at Coulomb's largest searched friction, where
    # plain passes converge slowest (by ~0.8 a pass): the accelerated passes end within 3 % of the rate's
    # standard deviation (RMS) of the plain passes run 300 times to 1e-9 (the same map, mix 0), and say
    # nothing; stopped after two passes they say they did not converge.
    import warnings
    from ev3bike.lab import predict as P
    from ev3bike.logs import read_log
    from ev3bike.physics.effects import Coulomb
    log = read_log(nominal_ride)
    top = Coulomb.search["torque_nm"][1]
    with warnings.catch_warnings():
        warnings.simplefilter("error", P.FrictionNotConverged)
        fast, plant = _filtered_states(log, top)
    with monkeypatch.context() as m:
        m.setattr(P, "FRICTION_MIX", 0)
        m.setattr(P, "FRICTION_PASSES", 300)
        m.setattr(P, "FRICTION_PASS_TOL", 1e-9)
        with warnings.catch_warnings():
            warnings.simplefilter("error", P.FrictionNotConverged)
            plain, _ = _filtered_states(log, top)
    ok = np.isfinite(plain[:, 3])
    off = np.sqrt(np.mean((fast[ok, 3] - plain[ok, 3]) ** 2)) / plant.rate_sd(0)
    assert off < 0.03, off
    # the friction moves the estimate by far more than that: the comparison is not of two friction-free filters
    free, _ = _filtered_states(log, 0.0)
    assert np.sqrt(np.mean((free[ok, 3] - plain[ok, 3]) ** 2)) / plant.rate_sd(0) > 30 * off
    monkeypatch.setattr(P, "FRICTION_PASSES", 2)
    with pytest.warns(P.FrictionNotConverged, match="did not converge"):
        _filtered_states(log, top)


def test_the_mean_frictions_table_stays_small_for_a_tiny_rate_uncertainty():
    # the table's step is an eighth of the larger of the rate's uncertainty and the friction's own width
    # (Coulomb's 0.05 rad/s): a standard deviation of 1e-6 rad/s makes a table no larger than one at the
    # width, and its mean is then the friction itself (to the table's linear interpolation: step^2 / 8 times
    # the tanh's largest curvature 0.77 T / eps^2 is 0.15 % of the torque at a step of eps / 8)
    from ev3bike.lab.predict import mean_friction
    from ev3bike.physics.effects import Coulomb
    e = Coulomb(torque_nm=0.006)
    tiny, wide = mean_friction([e], 1e-6), mean_friction([e], Coulomb.eps_radps)
    assert tiny.table.size <= wide.table.size
    rates = np.linspace(-0.3, 0.3, 61)
    np.testing.assert_allclose(tiny(rates), -e.friction_nm(rates), rtol=0, atol=2e-3 * 0.006)


def test_the_fixed_point_takes_at_least_one_pass_and_stops_under_its_tolerance():
    """``predict.fixed_point`` on ``G(x) = x / 2 + 1`` (fixed point 2, residual halving each plain pass): with one
    pass allowed it returns that pass's ``G(x)`` and residual; with more it stops at the first pass under ``tol``
    (Anderson's mix solves this linear map at once); no pass at all is refused."""
    from ev3bike.lab.predict import fixed_point
    x0 = np.zeros((5, 4))
    g, r, k = fixed_point(lambda x: x / 2.0 + 1.0, x0, 1e-12, passes=1, mix=3)
    assert k == 1 and r == 1.0 and np.array_equal(g, np.ones((5, 4)))
    g, r, k = fixed_point(lambda x: x / 2.0 + 1.0, x0, 1e-9, passes=30, mix=3)
    assert r < 1e-9 and 1 < k < 30 and np.allclose(g, 2.0, atol=1e-9)
    with pytest.raises(ValueError, match="passes 0"):
        fixed_point(lambda x: x, x0, 1e-9, passes=0)
