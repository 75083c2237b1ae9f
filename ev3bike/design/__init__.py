"""Offline design (PC): LQR, lqrd, Kalman predictor, gain schedule, gains file.

From a bike's state space (``ev3bike.physics.state_space``) to the gains file
the brick reads; see ``docs/design.md``.
"""
from ev3bike.design.kalman import c2d_zoh, kalman_delayed, kalman_predictor, lqe
from ev3bike.design.lqr import dlqr, lqr, lqrd, sampled_cost
from ev3bike.design.schedule import (DesignSettings, Schedule, SpeedDesign, design_at, design_schedule,
                                     require_stable)

__all__ = ["c2d_zoh", "kalman_delayed", "kalman_predictor", "lqe", "dlqr", "lqr", "lqrd", "sampled_cost",
           "DesignSettings", "Schedule", "SpeedDesign", "design_at", "design_schedule", "require_stable"]
