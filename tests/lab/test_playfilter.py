"""The state filter over the two-body steer (motor shaft and fork coupled through the play)."""
import numpy as np
import pytest

from ev3bike.testing import rides as ridegen
from ev3bike.logs import read_log
from ev3bike.physics.model import nominal_model
from ev3bike.lab.playfilter import PlayFilter, contact_modes
from ev3bike.lab.predict import predict
from ev3bike.physics import load_params
from ev3bike.physics.effects import make_effect
from ev3bike.physics.plant import Plant

WIDTH = 0.06

pytestmark = pytest.mark.slow       # a whole ride and its lab work per module


def _plant():
    return Plant(load_params("lego"), [make_effect("backlash", width_rad=WIDTH)])


def test_contact_modes_are_the_plants_derivative_in_each_mode():
    plant = _plant()
    modes = contact_modes(plant, 0.531)
    rng = np.random.default_rng(5)
    h = WIDTH / 2
    for j, gap_range in enumerate([(-h, h), (h, h + 0.05), (-h - 0.05, -h)]):
        A, B = modes[j]
        for _ in range(20):
            s = rng.normal(scale=[0.05, 0.1, 0.5, 2.0, 0.0, 2.0])
            s[4] = s[1] + rng.uniform(*gap_range)
            tau, torque = rng.normal(scale=0.05), rng.normal(scale=0.01, size=2)
            want = plant.derivative(s, 0.531, tau, torque)
            got = A @ s + B @ np.array([tau, torque[0], torque[1], 1.0])
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.max(np.abs(want)))


def test_refuses_a_rigid_steer():
    with pytest.raises(ValueError, match="steer play"):
        PlayFilter(Plant(load_params("lego")), 0.531, 0.01, np.eye(2), np.eye(2), 1.0)


@pytest.fixture(scope="module")
def play_ride(tmp_path_factory):
    """A 20-s ride through the runtime with 0.06 rad of play; the plant's true state at every tick."""
    truth = []
    path = ridegen.runtime_ride(str(tmp_path_factory.mktemp("play")), ("backlash:width_rad=%g" % WIDTH,),
                                seed=3, duration_s=20.0, amplitude=0.1, truth=truth)
    log = read_log(path)
    at = {int(round(t * 100)): s for t, s in truth}
    return log, np.array([at[int(round(t * 100))] for t in log.t_s])


def test_filter_finds_the_fork_inside_the_play(play_ride):
    log, truth = play_ride
    a, b = log.segments()[0]
    pred = predict(log, nominal_model().with_effect(make_effect("backlash", width_rad=WIDTH)), (1,))
    est = pred.prepared.state6[a:b][100:]          # after a second of filtering
    true = truth[a:b][100:]
    gap_true = true[:, 4] - true[:, 1]
    gap_est = est[:, 4] - est[:, 1]
    free = np.mean(np.abs(gap_true) <= WIDTH / 2)
    assert free > 0.2            # the fork spends a good share of the ride loose in the play
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))
    # "the fork is on the motor" (the encoder read as the fork) is off by the gap itself
    assert rms(gap_est - gap_true) < 0.35 * rms(gap_true)
    assert rms(est[:, 1] - true[:, 1]) < 0.35 * rms(gap_true)
    assert rms(est[:, 2] - true[:, 2]) < 0.3 * rms(true[:, 2])      # the lean rate


def test_true_play_predicts_better_than_the_rigid_steer(play_ride):
    log, _ = play_ride
    from ev3bike.lab.diagnose import SCORE_HORIZONS, ErrorScale, split_masks
    _, _, scored = split_masks(log)
    rigid = predict(log, nominal_model(), SCORE_HORIZONS)
    scale = ErrorScale(rigid, scored)
    play = predict(log, nominal_model().with_effect(make_effect("backlash", width_rad=WIDTH)), SCORE_HORIZONS)
    assert scale.relative(play) < 0.6


def test_windows_of_the_filter_agree_with_one_run_over_the_ride(play_ride):
    # the lab runs the filter over 5-s windows, each from 3 s earlier, all at once: after its
    # lead-in a window has forgotten its start (predict.PLAY_LEAD_TICKS)
    from ev3bike.lab import predict as lab_predict
    log, _ = play_ride
    model = nominal_model().with_effect(make_effect("backlash", width_rad=WIDTH))
    windowed = predict(log, model, (1,)).prepared
    assert len(lab_predict._play_windows(windowed.segments, None)) > 2
    a, b = windowed.segments[0]
    lin = lab_predict.plant_for(model, log.dt_s)
    pf = PlayFilter(windowed.physics, windowed.speed, log.dt_s, lin.Qn, lin.R, lin.gyro_gain)
    s0, P0 = pf.initial(windowed.y[a:a + 1, 0], lin.R[0, 0])
    one = pf.run(windowed.y[None, a:b], lab_predict.play_torque_nm(windowed)[None, a:b], s0, P0)[0]
    after = slice(lab_predict.PLAY_CHUNK_TICKS, None)      # the first window is the same run
    diff = (windowed.state6[a:b] - one)[after]
    rms = lambda x: np.sqrt(np.mean(x ** 2, axis=0))
    gap = (one[:, 4] - one[:, 1])[after]
    assert rms(diff[:, 4] - diff[:, 1]) < 0.1 * rms(gap)       # where the fork is in the play
    assert np.all(rms(diff[:, [2, 3, 5]]) < 0.1 * rms(one[after][:, [2, 3, 5]]))   # the rates
    assert rms(diff[:, 0]) < 0.2 * rms(one[after][:, 0])      # the lean: the slowest to forget


def test_capped_start_ticks_give_nearly_the_predictions_of_all(play_ride):
    # diagnose predicts a model with play from every m-th 1-s block only (PLANT_STARTS), the
    # filter run over those blocks after its lead-in: nearly what a run over the whole ride gives
    log, _ = play_ride
    model = nominal_model().with_effect(make_effect("backlash", width_rad=WIDTH))
    full = predict(log, model, (1, 2))
    part = predict(log, model, (1, 2), plant_starts=len(log) // 3)
    have = ~np.isnan(part.yhat[2][:, 0])
    assert 0.2 < np.mean(have) < 0.45
    diff = part.yhat[2][have] - full.yhat[2][have]
    err = full.error(2)[have]
    assert np.all(np.sqrt(np.mean(diff ** 2, axis=0)) < 0.15 * np.sqrt(np.mean(err ** 2, axis=0)))


def test_the_filters_step_is_the_plants_physics_at_contacts():
    # from random states near the teeth, 5 ticks of random duty: the filter's mean step (no
    # measurement: R huge) against the plant integrated at 10-us substeps; the filter switches mode
    # where the gap meets the edge, and stays about as close to that as the plant's own 1-ms RK4
    plant = _plant()
    fine = _plant()
    fine.max_substep_s = 1e-5
    rng = np.random.default_rng(1)
    W, T = 200, 5
    s0 = np.zeros((W, 6))
    s0[:, 0], s0[:, 1] = rng.normal(0, 0.01, W), rng.normal(0, 0.05, W)
    s0[:, 2], s0[:, 3], s0[:, 5] = rng.normal(0, 0.1, W), rng.normal(0, 1.0, W), rng.normal(0, 1.0, W)
    s0[:, 4] = s0[:, 1] + rng.uniform(-0.035, 0.035, W)      # inside the play or just touching
    u = rng.uniform(-0.5, 0.5, (W, T))
    pf = PlayFilter(plant, 0.531, 0.01, 1e-5 * np.eye(2), 1e9 * np.eye(2), 0.985)
    tau = np.concatenate([plant.k * u, np.zeros((W, 1))], axis=1)
    mean = pf.run(np.zeros((W, T + 1, 2)), tau, s0, np.broadcast_to(1e-8 * np.eye(6), (W, 6, 6)).copy())[:, T]
    ref, own = s0.copy(), s0.copy()
    for k in range(T):
        ref = fine.step(ref, u[:, k], 0.531, 0.01)
        own = plant.step(own, u[:, k], 0.531, 0.01)
    rms = lambda x: np.sqrt(np.mean(x ** 2, axis=0))
    assert np.all(rms(mean - ref)[1:4] < 2.0 * rms(own - ref)[1:4])
    assert rms(mean - ref)[3] < 0.05 * rms(ref[:, 3])          # the fork's rate within 5 %


def test_predicted_lean_is_the_two_body_plants(play_ride):
    # the view draws Prediction.lean: for a model with play, the physics plant stepped from the
    # filter's six states with the measured duty
    log, _ = play_ride
    model = nominal_model().with_effect(make_effect("backlash", width_rad=WIDTH))
    pred = predict(log, model, (1, 10))
    prep = pred.prepared
    a, b = log.segments()[0]
    for t in (a + 150, b - 40):
        s = prep.physics.initial_state(prep.state6[t, :4])
        s[4:6] = prep.state6[t, 4:6]
        for j in range(1, 11):
            # the ride's 2-ms steer latency: the tick before's duty until it, then the tick's
            late = prep.latency_s
            assert late == pytest.approx(0.002)
            s = prep.physics.step(s, prep.u_prev[t + j - 1], prep.speed, late)
            s = prep.physics.step(s, prep.u_eff[t + j - 1], prep.speed, prep.dt - late, t=late)
        assert pred.lean[10][t + 10] == pytest.approx(s[0], rel=1e-9, abs=1e-12)
        assert pred.yhat[10][t + 10, 0] == pytest.approx(s[4], rel=1e-9, abs=1e-12)
