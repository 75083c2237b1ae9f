"""Motor identification (thesis 2.4) on simulated step responses with a quantised encoder."""
import math

import numpy as np
import pytest

from ev3bike.lab.motorid import THESIS_TABLE_2_1, areas_tau, motor_id, thesis_check
from ev3bike.onboard.motorstep import StepLog, parse_duties, run

# Motor constants of the thesis's parameters (Appendix A): J = 2.873e-4 kg m^2, beta = 0.006689 N m s;
# the torque per duty chosen so the free speed at D = 40 % is table 2.1's 13.09 rad/s.
J, BETA, BAR = 2.873e-4, 0.006689, 0.0076
N_PER_DUTY = 13.09 * BETA / 0.40


def simulated_steps(path, inertia, duties=(40, 50, 60, 70), step_s=1.0, sample_s=0.002, rng=None):
    """Exact first-order response, encoder quantised to whole degrees (+ a random start phase)."""
    rng = rng or np.random.default_rng(0)
    log = StepLog(path, ["ev3bike-motorstep/1", "steer_gear: 1.0"])
    tau = inertia / BETA
    for i, d in enumerate(duties):
        A = N_PER_DUTY * d / 100.0 / BETA
        phase = rng.uniform(0, 1)
        for k in range(int(round(step_s / sample_s)) + 1):
            t = k * sample_s
            theta = A * (t - tau * (1 - math.exp(-t / tau)))
            log.row(i, d, int(round(t * 1e6)), int(math.floor(math.degrees(theta) + phase)))
    log.close()
    return path


def test_thesis_tables_arithmetic():
    # Thesis 2.4, tables 2.1 and 2.2: tau = 0.0430 s, tau_c = 1.1350 s.
    c = thesis_check()
    assert c.tau == pytest.approx(0.0430, abs=1e-4)
    assert c.tau_c == pytest.approx(1.1350, abs=1e-4)
    # F_a = I_c / tau_c is the script's beta (Appendix A: ba = 0.006689) to 0.2 %
    assert c.result.F_a == pytest.approx(0.006689, rel=2e-3)
    # the thesis's motor constants give k u / beta = 4.7 rad/s at u = 0.4; its Table 2.1 measured 13.1, about 2.8x
    assert c.free_speed_model_d40 == pytest.approx(4.67, abs=0.01)
    assert c.mismatch == pytest.approx(2.8, abs=0.05)
    assert "2.8x" in c.summary()


def test_areas_method_on_exact_response():
    t = np.arange(0, 1.0, 0.001)
    tau, A = 0.043, 13.09
    theta = A * (t - tau * (1 - np.exp(-t / tau)))
    est, A_est, icpt = areas_tau(t, theta)
    assert est == pytest.approx(tau, rel=0.01)
    assert icpt == pytest.approx(tau, rel=0.01)
    assert A_est == pytest.approx(A, rel=1e-3)


def test_motor_id_quantised_free_and_bar(tmp_path):
    free = simulated_steps(str(tmp_path / "free.csv"), J, step_s=1.0)
    bar = simulated_steps(str(tmp_path / "bar.csv"), J + BAR, step_s=8.0, sample_s=0.01)
    r = motor_id(free, bar, v_max=10.0)
    assert r.tau == pytest.approx(J / BETA, rel=0.05)
    assert r.tau_c == pytest.approx((J + BAR) / BETA, rel=0.02)
    assert r.damping_exact == pytest.approx(BETA, rel=0.05)
    assert r.inertia_exact == pytest.approx(J, rel=0.1)
    # the thesis's shortcut neglects J against I_c: b low by J / (J + I_c) = 3.6 %
    assert r.damping == pytest.approx(BETA * BAR / (BAR + J), rel=0.05)
    assert r.S == pytest.approx(N_PER_DUTY / BETA, rel=0.02)
    assert r.kt_over_ra == pytest.approx(r.S * r.damping / 10.0, rel=1e-9)
    for (d, A, _), A_est in zip(THESIS_TABLE_2_1[:1], r.free.speeds[:1]):
        assert A_est == pytest.approx(A, rel=0.02)


def test_motorstep_on_fake_backend(tmp_path):
    from ev3bike.sim.backend import FakeHardware
    from ev3bike.onboard.gains import load_gains
    import os
    gains = load_gains(os.path.join(os.path.dirname(__file__), "..", "..", "gains", "default.yaml"))
    hw = FakeHardware(seed=1, obstacle_m=None)
    hw.open(gains.hardware)
    rows = []

    class Log(object):
        def row(self, *a):
            rows.append(a)

    n = run(hw, [40, -40], 0.2, Log(), rest_s=0.1, sample_s=0.01)
    assert n == 40
    assert [r[1] for r in rows].count(40) == 21
    assert hw.world.steer_pct == 0                          # motor stopped at the end
    moved = [r[3] for r in rows if r[1] == 40]
    assert moved[-1] > moved[0]                              # the steer turned with +40 %


def test_parse_duties():
    assert parse_duties("40,50, 60,70") == [40, 50, 60, 70]
    from ev3bike.errors import UserError
    for bad in ("", "40,x", "0", "120"):
        with pytest.raises(UserError):
            parse_duties(bad)


def test_cli_thesis_and_logs(tmp_path, capsys):
    from ev3bike.cli import main
    assert main(["lab", "motor-id", "--thesis"]) == 0
    assert "2.8x" in capsys.readouterr().out
    free = simulated_steps(str(tmp_path / "free.csv"), J)
    assert main(["lab", "motor-id", free]) == 0
    assert "tau = 0.04" in capsys.readouterr().out
    assert main(["lab", "motor-id"]) == 2


def _motor_step(log_dir, *extra):
    """``python3 -m ev3bike motor-step`` on the simulated bike (in-process); the log's path."""
    import glob
    from ev3bike.onboard.motorstep import main as motor_step
    assert motor_step(["--backend", "fake", "--duty", "40,50,60,70", "--log-dir", str(log_dir)] + list(extra)) == 0
    return glob.glob(str(log_dir / "motorstep-*.csv"))[0]


def test_motor_id_end_to_end_on_the_simulated_bike(tmp_path, capsys):
    # thesis 2.4's two experiments on the simulated steer motor: off the fork with a free shaft,
    # then with the inertial bar (I_c = 0.0076 kg m^2); the simulated motor is the lego parameters'
    from ev3bike.cli import main
    from ev3bike.physics import load_params
    from ev3bike.physics.statespace import motor_constants
    k, beta, J = motor_constants(load_params("lego"))
    # the motor alone: no write latency (below: a write latency adds to tau)
    free = _motor_step(tmp_path / "free", "--world", "steer_bench_inertia_kgm2=0", "--world", "steer_latency_s=0")
    bar = _motor_step(tmp_path / "bar", "--world", "steer_bench_inertia_kgm2=0.0076", "--world", "steer_latency_s=0",
                      "--step-s", "8", "--rest-s", "6")
    r = motor_id(free, bar)
    assert r.tau == pytest.approx(J / beta, rel=0.05)
    assert r.tau_c == pytest.approx((J + BAR) / beta, rel=0.05)
    assert r.S == pytest.approx(k / beta, rel=0.01)                 # steady speed per unit duty
    assert r.inertia_exact == pytest.approx(J, rel=0.1)
    assert r.damping_exact == pytest.approx(beta, rel=0.1)
    assert r.n == pytest.approx(k, rel=0.1)
    capsys.readouterr()
    assert main(["lab", "motor-id", str(tmp_path / "free"), "--bar-log", str(tmp_path / "bar")]) == 0
    assert "without neglecting I" in capsys.readouterr().out
    # with a write latency L the step starts late: the intercept reads tau + L. L = 6 ms, three times the
    # simulated brick's default, so that the tolerance (1.5 ms) tells it from no latency and from 4 ms
    late = motor_id(_motor_step(tmp_path / "late", "--world", "steer_bench_inertia_kgm2=0",
                                "--world", "steer_latency_s=0.006"))
    assert np.mean(late.free.taus_intercept) == pytest.approx(J / beta + 0.006, abs=0.0015)


def test_motor_id_refuses_data_it_cannot_identify_from(tmp_path, capsys):
    from ev3bike.cli import main
    # the steer motor left on the bike: the fork runs into its stop and stays there
    stuck = _motor_step(tmp_path / "stuck")
    assert main(["lab", "motor-id", stuck]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "step 1 (D = 40 %)" in err and "did not turn" in err
    # the bar's run too short for its 1.2 s time constant: no steady speed
    short = _motor_step(tmp_path / "short", "--world", "steer_bench_inertia_kgm2=0.0076", "--step-s", "1")
    assert main(["lab", "motor-id", short]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ("no steady speed" in err or "does not fit in the step" in err)
    # a free run given as the bar's
    free = _motor_step(tmp_path / "free", "--world", "steer_bench_inertia_kgm2=0")
    assert main(["lab", "motor-id", free, "--bar-log", free]) == 2
    assert "was the inertial bar on the shaft?" in capsys.readouterr().err
