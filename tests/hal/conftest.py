"""Fixtures: a fake ev3dev sysfs tree with the simulated bike behind it, and the real ev3 backend on it."""
import pytest

from hal_rig import Rig, hardware


@pytest.fixture
def make_rig(tmp_path):
    rigs = []

    def make(hardware_config=None, seed=1, name="sys", world_config=None):
        rig = Rig(tmp_path / name, hardware_config or hardware(), seed=seed, world_config=world_config)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()
