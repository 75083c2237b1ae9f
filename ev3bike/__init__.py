"""ev3bike: software for the self-balancing LEGO Mindstorms EV3 bike.

This module is imported on the brick (CPython 3.5): keep it to the standard
library.
"""
__version__ = "0.1.0"
