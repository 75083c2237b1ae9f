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
