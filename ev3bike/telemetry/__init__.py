"""The PC's side of the brick link: ``ev3bike watch`` (live telemetry and its copy) and ``ev3bike fetch``.

The brick's side is :mod:`ev3bike.onboard.telemetry`; docs/telemetry.md says how to use both.
"""
