"""Steer-motor identification from step responses, as the thesis does it (section 2.4).

Model (thesis eq. 2.8-2.10): ``I w' + b w = n D``, so the speed's response to a
duty step is first order, ``w = A (1 - exp(-t / tau))`` with ``tau = I / b``.

* **Areas method** (thesis 2.4, figure 2.2): with ``theta(t)`` the area under the
  speed response (the encoder angle itself) and ``A`` the steady speed,
  ``theta(t) / (A t) = 1 - tau/t (1 - exp(-t/tau))`` equals ``1/e`` at ``t = tau``.
  ``A`` is the slope of the angle over the last 40 % of the step; ``tau`` is
  where the ratio crosses ``1/e`` (interpolated). As a cross-check the same
  area gives ``tau = T - theta(T) / A`` (the area between ``A`` and the response
  is ``A tau``), read off the straight-line fit's intercept.
* **Inertial bar** (second run, ``I_c`` = 0.0076 kg m^2, thesis): ``tau_c = (I + I_c) / b``.
  The thesis neglects ``I`` against ``I_c``: ``F_a = I_c / tau_c``, motor inertia
  ``I = tau F_a``, damping ``b = I / tau`` (= ``F_a``). Without neglecting ``I``:
  ``b = I_c / (tau_c - tau)``, ``I = tau b``; both are reported.
* **Gain**: ``S`` = slope of steady speed against duty (rad/s per unit duty) over
  the free run's steps; ``n = S b`` (N m per unit duty, the model's ``k``) and
  ``kt/Ra = n / V_max``.

Thesis tables 2.1 and 2.2 (:data:`THESIS_TABLE_2_1`, :data:`THESIS_TABLE_2_2`)
average to tau = 0.0430 s and tau_c = 1.1350 s; :func:`thesis_check` redoes
that arithmetic and the thesis's own mismatch: its parameters file's
``k = 10 * 0.007806`` N m and ``beta = 0.006689`` N m s predict a free speed
``k u / beta`` = 4.7 rad/s at D = 40 %, while table 2.1 measured 13.1 rad/s.
"""
import math

import numpy as np

from ev3bike.errors import ConfigError, UserError

#: (D %, A rad/s, tau s) as printed in the thesis, table 2.1 (free motor)
THESIS_TABLE_2_1 = ((40, 13.0900, 0.0410), (50, 15.5334, 0.0485), (60, 17.9769, 0.0390), (70, 20.4204, 0.0433))
#: (D %, A rad/s, tau_c s), table 2.2 (with the inertial bar)
THESIS_TABLE_2_2 = ((40, 10.9083, 1.1300), (50, 12.9154, 1.1900), (60, 14.8353, 1.1200), (70, 16.5806, 1.1000))
BAR_INERTIA_KGM2 = 0.0076


#: the encoder's resolution, rad (1 degree): what "did not turn" and "steady" are measured against
ENCODER_RAD = math.radians(1.0)


def areas_tau(t, theta, tail=0.4):
    """``(tau, A, tau_intercept)`` of one step response: angle ``theta`` (rad) at times ``t`` (s) from the step.

    Refused (a UserError saying why, for the caller to name the step) where the data cannot
    give them: the motor did not turn (at its stop, or unpowered), it was still turning when
    the step began (too short a rest before it), or its speed was not yet steady at the end
    (the step too short for its time constant).
    """
    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float) - theta[0]
    T = t[-1]
    sel = t >= (1.0 - tail) * T
    if np.count_nonzero(sel) < 3:
        raise UserError("step too short to find the steady speed")
    A, c = np.polyfit(t[sel], theta[sel], 1)
    if abs(A) * tail * T < 3 * ENCODER_RAD:
        raise UserError("the motor did not turn (%.2g rad/s over the step's last %.0f %%): is the shaft free, "
                        "not at the fork's stop?" % (A, 100 * tail))
    # the steady part: its two halves turn at the same speed, to the encoder's resolution
    half = sel & (t < (1.0 - tail / 2) * T)
    if np.count_nonzero(half) >= 3 and np.count_nonzero(sel & ~half) >= 3:
        A1 = np.polyfit(t[half], theta[half], 1)[0]
        A2 = np.polyfit(t[sel & ~half], theta[sel & ~half], 1)[0]
        if abs(A2 - A1) * tail * T / 2 > 4 * ENCODER_RAD + 0.02 * abs(A) * tail * T / 2:
            raise UserError("no steady speed by the step's end (%.3g then %.3g rad/s): lengthen --step-s"
                            % (A1, A2))
    tau_icpt = -c / A
    # at rest when the step began: over its first 2 % it turned far less than at the steady speed
    # (from rest a first-order response turns A t^2 / (2 tau) at first; a turning shaft w0 t)
    early = t <= max(0.02 * T, t[min(3, len(t) - 1)])
    if np.count_nonzero(early) >= 2 and abs(theta[early][-1]) > 0.5 * abs(A) * t[early][-1] + 2 * ENCODER_RAD:
        raise UserError("the motor was still turning when the step began: give it longer to stop (--rest-s)")
    if not 0 < tau_icpt < (1.0 - tail) * T:
        raise UserError("time constant %.3g s does not fit in the step (%.3g s): lengthen --step-s" % (tau_icpt, T))
    ok = t > 0
    ratio = theta[ok] / (A * t[ok])
    tt = t[ok]
    target = math.exp(-1.0)
    # the ratio crosses 1/e from below once the response has left the encoder's first counts:
    # the last sample below 1/e, then the first above (an early count can jump above and back)
    below = np.nonzero(ratio < target)[0]
    if not len(below) or below[-1] + 1 >= len(ratio):
        return float(tau_icpt), float(A), float(tau_icpt)
    i = below[-1] + 1
    r0, r1 = ratio[i - 1], ratio[i]
    tau = tt[i - 1] + (target - r0) * (tt[i] - tt[i - 1]) / (r1 - r0) if r1 != r0 else tt[i]
    return float(tau), float(A), float(tau_icpt)


class StepRun(object):
    """The steps of one motor-step log: ``duties`` (%), and per step ``tau``, ``speed`` (rad/s)."""

    def __init__(self, duties, taus, speeds, taus_intercept, source=""):
        self.duties = list(duties)
        self.taus = list(taus)
        self.speeds = list(speeds)
        self.taus_intercept = list(taus_intercept)
        self.source = source

    @property
    def tau(self):
        return float(np.mean(self.taus))

    def speed_slope(self):
        """``S``: least-squares slope of steady speed against duty fraction, rad/s per unit duty."""
        d = np.asarray(self.duties, dtype=float) / 100.0
        if len(d) < 2:
            return float(self.speeds[0] / d[0])
        return float(np.polyfit(d, self.speeds, 1)[0])


def read_steps(path, gear=None):
    """A ``motorstep`` CSV -> :class:`StepRun` (speeds in steer rad/s: motor deg / gear)."""
    meta = {}
    rows = []
    header = None
    from ev3bike.logs import read_lines
    for line in read_lines(path):
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, sep, val = line.lstrip("# ").partition(":")
            if sep:
                meta[key.strip()] = val.strip()
            continue
        if header is None:
            header = line.split(",")
            for c in ("step", "duty_pct", "t_us", "pos_deg"):
                if c not in header:
                    raise ConfigError(c, "column missing from the motor-step log", source=path)
            continue
        parts = line.split(",")
        if len(parts) != len(header):
            continue        # a line cut off by a crash
        try:
            values = [float(x) for x in parts]
        except ValueError:
            continue
        if all(math.isfinite(v) for v in values):      # nan/inf: as unreadable as text
            rows.append(values)
    if not rows:
        raise ConfigError("rows", "no samples in the motor-step log", source=path)
    a = np.array(rows)
    col = {name: a[:, header.index(name)] for name in ("step", "duty_pct", "t_us", "pos_deg")}
    if gear is None:
        try:
            gear = float(meta.get("steer_gear", 1.0))
        except ValueError:
            gear = float("nan")
        if not (math.isfinite(gear) and gear != 0 and abs(gear) <= 1e3):
            raise ConfigError("steer_gear", "expected a gear ratio (a number, not 0), got %r"
                              % meta.get("steer_gear"), source=path)
    duties, taus, speeds, icpts = [], [], [], []
    for s in np.unique(col["step"]):
        sel = col["step"] == s
        t = col["t_us"][sel] * 1e-6
        th = np.radians(col["pos_deg"][sel]) / gear
        try:
            tau, A, ti = areas_tau(t, th)
        except UserError as exc:
            raise UserError("%s: step %d (D = %d %%): %s" % (path, int(s) + 1, int(col["duty_pct"][sel][0]), exc))
        duties.append(int(col["duty_pct"][sel][0]))
        taus.append(tau)
        speeds.append(abs(A))
        icpts.append(ti)
    return StepRun(duties, taus, speeds, icpts, source=path)


class MotorId(object):
    """Result of :func:`motor_id`: the numbers and :meth:`summary`."""

    def __init__(self, free, bar=None, bar_inertia=BAR_INERTIA_KGM2, v_max=10.0):
        self.free = free
        self.bar = bar
        self.bar_inertia = bar_inertia
        self.v_max = v_max
        self.tau = free.tau
        self.S = free.speed_slope()
        if bar is not None:
            if not bar.tau > 1.5 * self.tau:
                raise UserError("%s: tau_c = %.4g s is not longer than the free motor's tau = %.4g s: was the "
                                "inertial bar on the shaft?" % (bar.source, bar.tau, self.tau))
            self.tau_c = bar.tau
            self.F_a = bar_inertia / self.tau_c                # thesis: neglects the motor's inertia
            self.inertia = self.tau * self.F_a
            self.damping = self.inertia / self.tau
            self.damping_exact = bar_inertia / (self.tau_c - self.tau) if self.tau_c > self.tau else float("nan")
            self.inertia_exact = self.tau * self.damping_exact
            self.n = self.S * self.damping                      # N m per unit duty (the model's k)
            self.kt_over_ra = self.n / v_max
        else:
            self.tau_c = self.F_a = self.inertia = self.damping = None
            self.damping_exact = self.inertia_exact = self.n = self.kt_over_ra = None

    def __repr__(self):
        return self.summary()

    def summary(self):
        """What ``ev3bike lab motor-id`` prints: per step tau and the steady speed, then I, b, n, kt/Ra."""
        L = ["free motor (%s):" % self.free.source]
        for d, tau, ti, A in zip(self.free.duties, self.free.taus, self.free.taus_intercept, self.free.speeds):
            L.append("  D = %3d %%: steady speed %.3f rad/s, tau = %.4f s (areas), %.4f s (intercept)" % (d, A, tau, ti))
        L.append("  tau = %.4f s (mean); slope S = %.3f rad/s per unit duty" % (self.tau, self.S))
        if self.bar is None:
            L.append("no --bar-log: inertia, damping and kt/Ra need the run with the inertial bar")
            return "\n".join(L)
        L.append("with the inertial bar (%s), I_c = %g kg m^2:" % (self.bar.source, self.bar_inertia))
        for d, tau, A in zip(self.bar.duties, self.bar.taus, self.bar.speeds):
            L.append("  D = %3d %%: steady speed %.3f rad/s, tau_c = %.4f s" % (d, A, tau))
        L += ["  tau_c = %.4f s" % self.tau_c,
              "as the thesis (motor inertia neglected against the bar's):",
              "  F_a = I_c / tau_c = %.6g N m s; I = tau F_a = %.4g kg m^2; b = I / tau = %.6g N m s"
              % (self.F_a, self.inertia, self.damping),
              "  without neglecting I: b = I_c / (tau_c - tau) = %.6g N m s, I = %.4g kg m^2"
              % (self.damping_exact, self.inertia_exact),
              "  n = S b = %.4g N m per unit duty (the model's k); kt/Ra = n / V_max = %.4g N m / V (V_max = %g V)"
              % (self.n, self.kt_over_ra, self.v_max)]
        return "\n".join(L)


def motor_id(log, bar_log=None, bar_inertia=BAR_INERTIA_KGM2, v_max=None):
    """Identify the steer motor from a free run (and a run with the inertial bar)."""
    if v_max is None:
        from ev3bike.physics import load_params
        m = load_params("lego").motor
        v_max = m.v_max if m is not None else 10.0
    free = read_steps(log) if isinstance(log, str) else log
    bar = None
    if bar_log is not None:
        bar = read_steps(bar_log) if isinstance(bar_log, str) else bar_log
    return MotorId(free, bar, bar_inertia, v_max)


class ThesisCheck(object):
    """The arithmetic of thesis 2.4 redone from its tables, and its mismatch with its parameters."""

    def __init__(self, kt_over_ra=0.007806, beta=0.006689, v_max=10.0):
        self.tau = float(np.mean([r[2] for r in THESIS_TABLE_2_1]))
        self.tau_c = float(np.mean([r[2] for r in THESIS_TABLE_2_2]))
        free = StepRun([r[0] for r in THESIS_TABLE_2_1], [r[2] for r in THESIS_TABLE_2_1],
                       [r[1] for r in THESIS_TABLE_2_1], [r[2] for r in THESIS_TABLE_2_1], "thesis table 2.1")
        bar = StepRun([r[0] for r in THESIS_TABLE_2_2], [r[2] for r in THESIS_TABLE_2_2],
                      [r[1] for r in THESIS_TABLE_2_2], [r[2] for r in THESIS_TABLE_2_2], "thesis table 2.2")
        self.result = MotorId(free, bar, BAR_INERTIA_KGM2, v_max)
        self.k_model = v_max * kt_over_ra
        self.beta_model = beta
        self.free_speed_model_d40 = self.k_model * 0.40 / beta
        self.free_speed_measured_d40 = THESIS_TABLE_2_1[0][1]
        self.mismatch = self.free_speed_measured_d40 / self.free_speed_model_d40

    def __repr__(self):
        return self.summary()

    def summary(self):
        """The thesis's arithmetic from its tables and its mismatch, as text."""
        r = self.result
        return "\n".join([
            "thesis tables 2.1/2.2: tau = %.4f s, tau_c = %.4f s (thesis: 0.0430, 1.1350)" % (self.tau, self.tau_c),
            "  F_a = %.6g N m s (thesis script beta = %.6g), I = %.4g kg m^2, kt/Ra from S = %.4g N m/V"
            % (r.F_a, self.beta_model, r.inertia, r.kt_over_ra),
            "mismatch: with k = %.4g N m and beta = %.6g N m s the free steer speed at D = 40 %% is "
            "k u / beta = %.2f rad/s; table 2.1 measured %.2f rad/s: %.1fx"
            % (self.k_model, self.beta_model, self.free_speed_model_d40, self.free_speed_measured_d40, self.mismatch)])


def thesis_check():
    """:class:`ThesisCheck` of the thesis's own tables 2.1 and 2.2 and parameters."""
    return ThesisCheck()
