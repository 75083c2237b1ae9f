"""What moves in the replay, computed from a ride: pose, path, wheels, kickstand.

Pure functions on numpy arrays in SI units. The path on the ground is the
kinematics of the linear Whipple bicycle (Meijaard et al. 2007, eq. 6 with
small angles): the rear frame's yaw rate is

    psi_dot = (V delta + c delta_dot) cos(lambda) / w

and the rear contact moves at V along the heading psi (x forward, y right, so a
positive psi turns right). V is the logged speed (``speed_mmps``).
"""
import math
from dataclasses import dataclass

import numpy as np

from ev3bike.logs import PHASES


@dataclass
class Motion:
    """Per-tick motion (full rate): the arrays the replay draws from."""

    t: np.ndarray          # s
    theta: np.ndarray      # lean, rad (positive right)
    delta: np.ndarray      # steer at the fork, rad (positive right)
    speed: np.ndarray      # m/s
    psi: np.ndarray        # yaw of the rear frame, rad
    x: np.ndarray          # rear contact on the ground, m
    y: np.ndarray
    rear_spin: np.ndarray  # rear wheel angle, rad (forward rolling positive)
    front_spin: np.ndarray
    kick: np.ndarray       # kickstand swing from its down position, rad (0 = down)
    kick_up: np.ndarray    # 0/1 as logged
    phase: np.ndarray      # index into PHASES (-1: other)
    steer_pct: np.ndarray
    drive_pct: np.ndarray


def integrate_path(t, speed, delta, delta_dot, wheelbase, trail, steer_axis_tilt):
    """Heading and position of the rear contact from the steer and speed histories.

    Trapezoidal integration of ``psi_dot = (V delta + c delta_dot) cos(lambda) / w``,
    ``x_dot = V cos psi``, ``y_dot = V sin psi``; starts at (0, 0) heading 0.
    """
    t = np.asarray(t, float)
    psi_dot = (speed * delta + trail * delta_dot) * math.cos(steer_axis_tilt) / wheelbase
    dt = np.diff(t)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (psi_dot[1:] + psi_dot[:-1]) * dt)])
    vx, vy = speed * np.cos(psi), speed * np.sin(psi)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)])
    return psi, x, y


def kick_reference(kick_deg, phase, meta=None):
    """The kickstand's down position (deg), as calibration found it.

    Thesis 3.2: calibration presses the kickstand down until it stops and keeps
    that position as the reference. The log's ``# calibration: kick_zero_deg=``
    when present; else the reading when calibration ended; else the first one.
    """
    if meta and "calibration.kick_zero_deg" in meta:
        try:
            return float(meta["calibration.kick_zero_deg"])
        except ValueError:
            pass
    calib = np.flatnonzero(phase == "calibrate")
    return float(kick_deg[calib[-1]] if len(calib) else kick_deg[0])


def motion_from_ride(ride, params):
    """The :class:`Motion` of a :class:`~ev3bike.view.ridelog.Replay` on a bike.

    Time and speed in SI come from the lab's log (``t_s``, ``speed_mps``); the
    estimator's angles are logged in micro-radians (``docs/architecture.md``).
    """
    c, log = ride.columns, ride.log
    t = log.t_s
    theta = c["theta_urad"] * 1e-6
    delta = c["delta_urad"] * 1e-6
    if "delta_dot_uradps" in ride.missing:
        delta_dot = np.gradient(delta, t) if len(t) > 1 else np.zeros_like(t)
    else:
        delta_dot = c["delta_dot_uradps"] * 1e-6
    speed = log.speed_mps
    psi, x, y = integrate_path(t, speed, delta, delta_dot, params.wheelbase, params.trail,
                               params.steer_axis_tilt)
    rear_r = float(params.bodies["rear_wheel"].radius)
    front_r = float(params.bodies["front_wheel"].radius)
    # the drive motor turns the rear wheel (its encoder, sign applied, counts forward)
    rear_spin = np.radians(c["drive_deg"] - c["drive_deg"][0])
    front_spin = rear_spin * rear_r / front_r        # rolling without slip
    ref = kick_reference(c["kick_deg"], ride.phase, ride.meta)
    # up or down is the distance from the calibrated down position; the sign of
    # the kickstand motor is a mounting choice, not needed to draw it
    kick = np.radians(np.clip(np.abs(c["kick_deg"] - ref), 0.0, 90.0))
    phase = np.full(len(t), -1)
    for code, name in enumerate(PHASES):
        phase[ride.phase == name] = code
    return Motion(t=t, theta=theta, delta=delta, speed=speed, psi=psi, x=x, y=y,
                  rear_spin=rear_spin, front_spin=front_spin, kick=kick,
                  kick_up=c["kick_up"].astype(float), phase=phase,
                  steer_pct=c["steer_pct"].astype(float), drive_pct=c["drive_pct"].astype(float))


def motion_from_arrays(t_s, theta_rad, delta_rad, params, like=None, delta_dot_radps=None,
                       speed_mps=None):
    """A :class:`Motion` from bare arrays, e.g. a model's prediction for the lab.

    What the arrays do not give (speed, wheels, kickstand, phase, duties, and
    the lean when ``theta_rad`` is None) is taken from ``like`` (the measured
    :class:`Motion`), interpolated at ``t_s``, so a prediction rides the same
    speed as the run it predicts; its path then starts where the run is at
    ``t_s[0]`` (a prediction may cover only the free part of a ride).
    """
    t = np.asarray(t_s, float)
    delta = np.asarray(delta_rad, float)
    if theta_rad is None and like is None:
        raise ValueError("theta_rad is needed when there is no measured motion to take it from")

    def borrowed(name, default=0.0):
        if like is None:
            return np.full_like(t, default)
        return np.interp(t, like.t, getattr(like, name))

    theta = borrowed("theta") if theta_rad is None else np.asarray(theta_rad, float)
    if not (t.shape == theta.shape == delta.shape) or t.ndim != 1 or len(t) < 2:
        raise ValueError("t_s, theta_rad and delta_rad must be 1-D arrays of one length (>= 2)")
    speed = borrowed("speed") if speed_mps is None else np.asarray(speed_mps, float)
    delta_dot = np.gradient(delta, t) if delta_dot_radps is None else np.asarray(delta_dot_radps, float)
    psi, x, y = integrate_path(t, speed, delta, delta_dot, params.wheelbase, params.trail,
                               params.steer_axis_tilt)
    if like is not None:
        # start on the run's path, in its heading, at the prediction's first time
        x0, y0, psi0 = (float(np.interp(t[0], like.t, v)) for v in (like.x, like.y, like.psi))
        x, y = x0 + x * math.cos(psi0) - y * math.sin(psi0), y0 + x * math.sin(psi0) + y * math.cos(psi0)
        psi = psi + psi0
    phase = (np.round(borrowed("phase", 1)).astype(int) if like is not None else np.ones(len(t), int))
    return Motion(t=t, theta=theta, delta=delta, speed=speed, psi=psi, x=x, y=y,
                  rear_spin=borrowed("rear_spin"), front_spin=borrowed("front_spin"),
                  kick=borrowed("kick"), kick_up=borrowed("kick_up"), phase=phase,
                  steer_pct=borrowed("steer_pct"), drive_pct=borrowed("drive_pct"))


def phase_segments(t, phase_names):
    """Runs of equal phase as ``[(t_start, t_end, name), ...]`` over the full data.

    A run ends where the next one starts (the last at the last tick).
    """
    names = np.asarray(phase_names)
    starts = np.flatnonzero(np.r_[True, names[1:] != names[:-1]])
    ends = np.r_[starts[1:], len(names) - 1]
    return [(float(t[s]), float(t[e]), str(names[s])) for s, e in zip(starts, ends)]


def decimate_index(n, max_points):
    """Indices of every k-th sample (first and last kept) so at most ``max_points`` remain."""
    if n <= max_points:
        return np.arange(n)
    step = int(math.ceil((n - 1) / float(max_points - 1)))
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def envelope(t, values, buckets):
    """Min/max of ``values`` in ``buckets`` equal time bins, as a polyline.

    Returns ``(t_env, v_env)`` with two points per non-empty bin (its minimum
    and maximum, in the order they occur), so a spike of one sample still shows
    in a chart drawn from far fewer points than the log has. Small inputs come
    back unchanged.
    """
    t = np.asarray(t, float)
    values = np.asarray(values, float)
    if len(t) <= 2 * buckets:
        return t, values
    edges = np.linspace(t[0], t[-1], buckets + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, buckets - 1)
    starts = np.flatnonzero(np.r_[True, which[1:] != which[:-1]])
    counts = np.diff(np.r_[starts, len(t)])
    bin_of = np.repeat(np.arange(len(starts)), counts)
    lo = np.minimum.reduceat(values, starts)
    hi = np.maximum.reduceat(values, starts)
    # first sample of each bin equal to its min (max): np.unique keeps the first occurrence
    i_lo = np.flatnonzero(values == lo[bin_of])
    i_lo = i_lo[np.unique(bin_of[i_lo], return_index=True)[1]]
    i_hi = np.flatnonzero(values == hi[bin_of])
    i_hi = i_hi[np.unique(bin_of[i_hi], return_index=True)[1]]
    idx = np.unique(np.r_[i_lo, i_hi])          # sorted: min and max in the order they occur
    return t[idx], values[idx]
