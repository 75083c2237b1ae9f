"""``python3 -m ev3bike``: the ride (brick or simulated bike); see :mod:`ev3bike.onboard.main`.

Python 3.5: this is the brick's entry point. The PC's ``ev3bike`` command
(design, simulation, lab) is :mod:`ev3bike.cli`.
"""
import sys

from ev3bike.onboard.main import main

if __name__ == "__main__":
    sys.exit(main())
