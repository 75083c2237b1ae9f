import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from ridegen import write_ride  # noqa: E402


@pytest.fixture(scope="session")
def ride_log(tmp_path_factory):
    """A synthetic 8 s ride written by the real log writer (ev3bike.onboard.log)."""
    return write_ride(tmp_path_factory.mktemp("logs"), duration_s=8.0, seed=1)
