import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from view_ridegen import write_ride  # noqa: E402


@pytest.fixture(scope="session")
def ride_log(tmp_path_factory):
    """A synthetic 8 s ride written by the real log writer (ev3bike.onboard.log)."""
    return write_ride(tmp_path_factory.mktemp("logs"), duration_s=8.0, seed=1)


@pytest.fixture(scope="session")
def real_ride_log(tmp_path_factory):
    """A ride of the simulated bike through the real runtime: ``python3 -m ev3bike --once``.

    A real process writes a real log (calibrate, run, stop at the simulated
    obstacle), exactly as a user gets it on a PC without a brick.
    """
    import glob
    import subprocess

    log_dir = tmp_path_factory.mktemp("real")
    done = subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--seed", "1",
                           "--log-dir", str(log_dir)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    logs = glob.glob(str(log_dir / "ride-*.csv"))
    assert len(logs) == 1, logs
    return logs[0]
