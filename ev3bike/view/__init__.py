"""The 3D replay of a ride: one self-contained HTML file per log (PC).

    >>> from ev3bike.view import render_html, PredictionOverlay
    >>> render_html("logs/ride-20260101-120000.csv", "lego", "ride.html")
    >>> render_html(log, "lego", "compare.html",
    ...             overlay=PredictionOverlay(t_s, theta_rad, delta_rad, label="model, k=10"))

``ev3bike view LOG`` is the command; ``docs/view.md`` explains the page.
"""
from .motion import Motion, integrate_path, motion_from_arrays, motion_from_ride
from .page import PredictionOverlay, build_data, render_html
from .ridelog import Replay, read_ride
from .scene import Scene, build_scene

__all__ = ["Motion", "PredictionOverlay", "Replay", "Scene", "build_data", "build_scene", "integrate_path",
           "motion_from_arrays", "motion_from_ride", "read_ride", "render_html"]
