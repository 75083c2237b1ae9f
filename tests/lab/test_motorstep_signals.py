"""The motor-step experiment ends cleanly on the signals an ssh session sends (a real process)."""
import os
import signal
import sys
import time

import pytest


@pytest.mark.parametrize("sig,status", [(signal.SIGHUP, 129), (signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_the_experiment_through_its_stop(tmp_path, sig, status, spawn):
    logs = tmp_path / "logs"
    child = spawn([sys.executable, "-m", "ev3bike", "motor-step", "--duty", "40,50", "--step-s", "300",
                   "--backend", "fake", "--log-dir", str(logs)], cwd=str(tmp_path))
    child.wait_until(lambda: logs.exists() and os.listdir(str(logs)), what="the experiment's log")
    time.sleep(0.5)
    child.signal(sig)
    status_seen, _out, err = child.finish()
    assert status_seen == status, err
    assert "Traceback" not in err
    (name,) = os.listdir(str(logs))
    with open(str(logs / name)) as f:
        assert f.read().rstrip().splitlines()[-1] == "# end: interrupted"    # written in the finally that stops the motor
