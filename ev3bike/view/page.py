"""Write the replay: one self-contained HTML file (data, script and style inlined).

The file needs no network and no server: open it in any browser. Its own
small renderer (``replay.js``, canvas 2D with a painter's sort) draws the bike
of :mod:`ev3bike.view.scene` moving as :mod:`ev3bike.view.motion` says, and
the charts beside it. The log itself is never changed; what is decimated is
only what the page draws: the animation frames (at most ``max_frames``) and
the charts (a min/max envelope of ``chart_buckets`` bins over the full data,
so a one-tick spike still shows).
"""
import base64
import html
import json
import math
import os
from dataclasses import dataclass
from importlib import resources

import numpy as np

from ev3bike.errors import UserError
from ev3bike.view import OVERLAY_MODES
from .motion import (PHASES, Motion, decimate_index, envelope, motion_from_arrays,
                     motion_from_ride, phase_segments)
from .ridelog import as_ride
from .scene import build_scene

MAX_FRAMES = 20000
CHART_BUCKETS = 1500

_FRAME_KEYS = ("t", "theta", "delta", "x", "y", "psi", "rear_spin", "front_spin", "kick",
               "kick_up", "phase", "speed")


@dataclass
class PredictionOverlay:
    """A model's prediction to show with a run: times and the two angles (SI).

    ``label`` names it in the page ("model, 10-step ahead"). The rest of the
    motion (speed, wheels, kickstand) is taken from the run it is shown with;
    so is the lean when ``theta_rad`` is None (a prediction of the steer only:
    the page then draws no predicted lean curve).
    """

    t_s: object
    theta_rad: object
    delta_rad: object
    label: str = "model"
    delta_dot_radps: object = None


def _b64(values):
    return base64.b64encode(np.ascontiguousarray(values, dtype="<f4").tobytes()).decode("ascii")


def _frames(motion, max_frames):
    idx = decimate_index(len(motion.t), max_frames)
    return {key: _b64(getattr(motion, key)[idx]) for key in _FRAME_KEYS}, len(idx)


def _series(t, values, buckets):
    te, ve = envelope(t, values, buckets)
    return {"t": _b64(te), "v": _b64(ve)}


def _charts(motion, buckets):
    return {
        "lean": _series(motion.t, np.degrees(motion.theta), buckets),
        "steer": _series(motion.t, np.degrees(motion.delta), buckets),
        "steer_pct": _series(motion.t, motion.steer_pct, buckets),
        "drive_pct": _series(motion.t, motion.drive_pct, buckets),
        "speed": _series(motion.t, motion.speed, buckets),
    }


def _load_params(params):
    if params is None or isinstance(params, (str, os.PathLike)):
        from ev3bike.physics import load_params
        return load_params(os.fspath(params) if params is not None else "lego")
    return params


def _asset(name):
    return resources.files("ev3bike.view").joinpath(name).read_text(encoding="utf-8")


def build_data(ride, params, overlay=None, overlay_mode="ghost", max_frames=MAX_FRAMES,
               chart_buckets=CHART_BUCKETS):
    """The page's data as a JSON-ready dict (what :func:`render_html` inlines)."""
    ride = as_ride(ride)
    params = _load_params(params)
    if overlay_mode not in OVERLAY_MODES:
        raise UserError("overlay mode must be one of %s, not %r" % (", ".join(OVERLAY_MODES), overlay_mode))
    scene = build_scene(params, kickstand="kick_deg" not in ride.missing)
    motion = motion_from_ride(ride, params)
    frames, n_frames = _frames(motion, max_frames)
    data = {
        "format": "ev3bike-replay/1",
        "title": os.path.basename(ride.source) or "ride",
        "source": ride.source,
        "params": getattr(params, "name", "") or str(getattr(params, "source", "")),
        "rows": len(ride),
        "duration": float(motion.t[-1] - motion.t[0]),
        "t0": float(motion.t[0]),
        "framesShown": n_frames,
        "stopReason": ride.stop_reason,
        "end": ride.end,
        "meta": {k: v for k, v in ride.meta.items() if "." not in k},
        "missing": list(ride.missing),
        "phases": phase_segments(motion.t, ride.phase),
        "phaseNames": list(PHASES),
        "scene": scene.to_json(),
        "notes": scene.notes,
        "frames": frames,
        "charts": _charts(motion, chart_buckets),
        "overlay": None,
    }
    if overlay is not None:
        if isinstance(overlay, PredictionOverlay):
            other = motion_from_arrays(overlay.t_s, overlay.theta_rad, overlay.delta_rad, params,
                                       like=motion, delta_dot_radps=overlay.delta_dot_radps)
            label = overlay.label
            lean_predicted = overlay.theta_rad is not None
        else:
            other_ride = as_ride(overlay)
            other = motion_from_ride(other_ride, params)
            label = os.path.basename(other_ride.source)
            lean_predicted = True
        o_frames, _ = _frames(other, max_frames)
        charts = _charts(other, chart_buckets)
        if not lean_predicted:
            del charts["lean"]          # the run's own lean, not a second curve of it
        data["overlay"] = {"label": label, "mode": overlay_mode, "frames": o_frames, "charts": charts}
    return data


def render_html(ride, params="lego", out=None, overlay=None, overlay_mode="ghost",
                max_frames=MAX_FRAMES, chart_buckets=CHART_BUCKETS):
    """Write the replay of ``ride`` to ``out`` (an .html path) and return the path.

    ``ride``: a log path, a :class:`~ev3bike.view.ridelog.Replay` or the lab's
    ``ev3bike.logs.RideLog``.
    ``params``: a parameters name or file (``"lego"``, ``"benchmark"``, a path) or a
    loaded ``BikeParams``.
    ``overlay``: another log, Replay or lab RideLog (a second run), or a :class:`PredictionOverlay` (a
    model's theta and delta over time), drawn as an orange second bike and dashed
    curves; ``overlay_mode`` ``"ghost"`` puts it on the measured bike, ``"side"``
    beside it.
    ``out`` defaults to the log's name with ``.html``.
    """
    data = build_data(ride, params, overlay, overlay_mode, max_frames, chart_buckets)
    if out is None:
        base = data["source"] or "ride"
        out = os.path.splitext(base)[0] + ".html"
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    title = "ev3bike replay: " + data["title"]
    page = (_asset("replay.html")
            .replace("{{TITLE}}", html.escape(title))
            .replace("{{STYLE}}", _asset("replay.css"))
            .replace("{{SCRIPT}}", _asset("replay.js"))
            .replace("{{DATA}}", payload))
    from ev3bike.outputs import write_text
    write_text(out, page, "--out")
    return out
