"""A ride too short to score on held-out blocks is refused, not given a verdict on nothing."""
import glob
import os
import subprocess
import sys


def test_the_default_ride_is_too_short_to_diagnose(tmp_path):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    ride = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--seed", "4", "--log-dir", str(tmp_path)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert ride.returncode == 0, ride.stderr
    (log,) = glob.glob(str(tmp_path / "ride-*.csv"))
    run = subprocess.run([sys.executable, "-m", "ev3bike.cli", "lab", "diagnose", log],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 2
    assert "no significant" not in run.stdout
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "too little free riding" in lines[0], run.stderr


def test_a_condition_true_on_nearly_every_tick_is_not_shown_as_one():
    from ev3bike.lab.diagnose import finite, telling_conditions
    conds = [dict(condition="steer-rate reversal (0.1 s after)", share=0.93, ratio=0.3),
             dict(condition="small |u| < 0.05", share=0.25, ratio=0.7)]
    shown, universal = telling_conditions(conds)
    assert [c["share"] for c in shown] == [0.25] and [c["share"] for c in universal] == [0.93]
    assert finite(float("inf"), "%.1f") == "n/a" and finite(2.0, "%.1f") == "2.0"
