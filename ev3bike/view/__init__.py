"""The 3D replay of a ride: one self-contained HTML file per log (PC).

    >>> from ev3bike.view import render_html, PredictionOverlay
    >>> render_html("logs/ride-20260101-120000.csv", "lego", "ride.html")
    >>> render_html(log, "lego", "compare.html",
    ...             overlay=PredictionOverlay(t_s, theta_rad, delta_rad, label="model, k=10"))

``ev3bike view LOG`` is the command; ``docs/view.md`` explains the page.
"""
from ev3bike.lazy import lazy_exports

#: how a second ride is drawn (``--overlay-mode``): here, so that the command's options need no numpy
OVERLAY_MODES = ("ghost", "side")

# imported on first use (ev3bike.lazy): the ev3bike command registers `ev3bike view` at every start
__all__ = lazy_exports(__name__, {
    "Motion": ".motion", "integrate_path": ".motion", "motion_from_arrays": ".motion", "motion_from_ride": ".motion",
    "PredictionOverlay": ".page", "build_data": ".page", "render_html": ".page",
    "Replay": ".ridelog", "read_ride": ".ridelog",
    "Scene": ".scene", "build_scene": ".scene",
})
