"""Offline design (PC): LQR, lqrd, Kalman predictor, gain schedule, gains file.

From a bike's state space (``ev3bike.physics.state_space``) to the gains file
the brick reads; see ``docs/design.md``.

    >>> from ev3bike.design import design_schedule, lqrd, kalman_delayed

The names below are imported on first use (:mod:`ev3bike.lazy`), so that importing
``ev3bike.design.cli`` for the ``ev3bike`` command does not load scipy.
"""
from ev3bike.lazy import lazy_exports

__all__ = lazy_exports(__name__, {
    "c2d_zoh": ".kalman", "kalman_delayed": ".kalman", "kalman_predictor": ".kalman", "lqe": ".kalman",
    "dlqr": ".lqr", "lqr": ".lqr", "lqrd": ".lqr", "sampled_cost": ".lqr",
    "DesignSettings": ".schedule", "Schedule": ".schedule", "SpeedDesign": ".schedule", "design_at": ".schedule",
    "design_schedule": ".schedule", "require_stable": ".schedule",
    "render_gains": ".gainsfile", "write_gains": ".gainsfile",
    "plot_eigenvalues": ".plot",
})
