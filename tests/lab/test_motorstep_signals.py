"""The motor-step experiment ends cleanly on the signals an ssh session sends (a real process)."""
import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("sig,status", [(signal.SIGHUP, 129), (signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_the_experiment_through_its_stop(tmp_path, sig, status):
    logs = tmp_path / "logs"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "ev3bike", "motor-step", "--duty", "40,50", "--step-s", "300",
                             "--backend", "fake", "--log-dir", str(logs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=str(tmp_path))
    try:
        deadline = time.time() + 60
        while not (logs.exists() and os.listdir(str(logs))) and time.time() < deadline:
            time.sleep(0.1)
        time.sleep(0.5)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    assert b"Traceback" not in err
    (name,) = os.listdir(str(logs))
    with open(str(logs / name)) as f:
        assert f.read().rstrip().splitlines()[-1] == "# end: interrupted"    # written in the finally that stops the motor
