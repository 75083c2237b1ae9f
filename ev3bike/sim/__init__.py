"""The simulated bike: the plant of :mod:`ev3bike.physics` in a world of motors, sensors and an obstacle.

:class:`World` is the simulated bike, stepped on a simulated clock;
:class:`WorldConfig` its settings beyond the bike parameters file.  The fake
hardware backend (:mod:`ev3bike.sim.backend`) and a fake sysfs tree both drive a
:class:`World`.  What it models and where each figure comes from:
``docs/sim.md``.
"""
from ev3bike.sim.config import WorldConfig
from ev3bike.sim.world import Readings, Truth, World

__all__ = ["World", "WorldConfig", "Readings", "Truth"]
