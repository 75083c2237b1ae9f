"""A fake ev3dev sysfs tree with the simulated bike behind it, and the real ev3 backend on it.

(Not in conftest.py: ``from conftest import`` finds tests/onboard's conftest when both directories run.)
"""
import copy

from ev3bike.hal.ev3 import Ev3Hardware
from ev3bike.testing.sysfs_kernel import SysfsWorld, build_tree
from ev3bike.sim import World

#: The ports and signs of docs/architecture.md's example gains file.
HARDWARE = {
    "steer": {"port": "outA", "sign": 1, "gear": 1.0},
    "drive": {"port": "outB", "sign": 1, "wheel_radius_m": 0.041},
    "kickstand": {"port": "outD", "sign": 1},
    "gyros": [{"port": "in2", "sign": 1}],
    "ultrasonic": {"port": "in4"},
}


def hardware(**changes):
    """A copy of :data:`HARDWARE` with whole sections replaced."""
    result = copy.deepcopy(HARDWARE)
    result.update(copy.deepcopy(changes))
    return result


class Rig(object):
    """A tree, its world and an Ev3Hardware on it (not yet opened)."""

    def __init__(self, root, hardware_config, seed=1, world_config=None):
        self.hardware_config = hardware_config
        self.tree = build_tree(str(root), hardware_config)
        self.bike = World(seed=seed, config=world_config, n_gyros=len(hardware_config["gyros"]))
        self.world = SysfsWorld(self.tree, self.bike, hardware_config)
        self.hw = Ev3Hardware(sysfs_root=str(root), clock=self.world)

    def close(self):
        self.hw.close()
        self.world.close()


