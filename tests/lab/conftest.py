import pytest


@pytest.fixture(scope="session")
def ride_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("rides"))


@pytest.fixture(scope="session")
def nominal_ride(ride_dir):
    """A 40-s identification ride through the real runtime, no hidden effect."""
    from ev3bike.testing import rides as ridegen
    return ridegen.runtime_ride(ride_dir, (), seed=11, duration_s=40.0)

