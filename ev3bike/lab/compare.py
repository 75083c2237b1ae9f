"""Compare a model with a ride: k-step-ahead fit, innovations, residual tests, plots.

``compare(log, model)`` returns a :class:`Comparison` with

* ``fit[k]``: fit % per channel of the k-step-ahead prediction from a
  Kalman-estimated state with the measured inputs, for each horizon ``k``
  (ticks), as MATLAB's ``compare(data, sys, k)``:
  ``fit = 100 (1 - |y - yhat| / |y - mean(y)|)``; ``k = 1`` is the one-step
  prediction, whose errors are the filter's innovations;
* ``whiteness``: Ljung-Box test of the innovations (25 lags, 1 % level) per
  channel, with the autocorrelation and its 99 % band (as MATLAB ``resid``);
* ``xcorr``: innovation-input cross-correlation for lags -25..25 with the 99 %
  band; a peak at a *positive* lag means the effect of u(t - lag) is
  mis-modelled; negative lags reflect the feedback (always present on a
  balancing bike) and are not counted against the model;
* ``plot(dir)``: PNGs of measured against predicted and of the residuals with
  the worst windows marked.

A free-run simulation is not a valid comparison for this open-loop unstable
bike (poles near +9 and +3 1/s): it diverges within a second whatever the model.
"""
import os

import numpy as np
from scipy.stats import chi2
from scipy.stats import f as fdist

from ev3bike.lab.predict import CHANNELS, HORIZONS, predict

FREE_RUN_NOTE = ("k-step predictions restart every tick from a Kalman-estimated state; a free-run "
                 "simulation is not a valid comparison for this open-loop unstable bike (it diverges "
                 "within a second whatever the model) and is not shown.")
MAX_LAG = 25
Z99 = 2.576


def fit_percent(y, yhat):
    """MATLAB ``compare``'s NRMSE fit, per column, over rows where ``yhat`` is defined."""
    ok = ~np.isnan(yhat[:, 0])
    y, yhat = y[ok], yhat[ok]
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return 100.0 * (1.0 - np.linalg.norm(y - yhat, axis=0) / np.where(den > 0, den, np.nan))


def acf(e, max_lag=MAX_LAG):
    """Autocorrelation of ``e`` at lags 0..max_lag (lag 0 = 1)."""
    e = e - e.mean()
    d = float(np.dot(e, e))
    return np.array([np.dot(e[:len(e) - k], e[k:]) / d for k in range(max_lag + 1)])


def ljung_box(e, max_lag=MAX_LAG):
    """``Q = N (N + 2) sum_k r_k^2 / (N - k)``, chi-squared with ``max_lag`` degrees of freedom."""
    n = len(e)
    r = acf(e, max_lag)[1:]
    q = n * (n + 2) * np.sum(r ** 2 / (n - np.arange(1, max_lag + 1)))
    return float(q), float(chi2.sf(q, max_lag))


def xcorr(e, u, max_lag=MAX_LAG):
    """Normalised cross-correlation ``r(lag) = corr(e[t], u[t - lag])``, lags -max..max."""
    e = e - e.mean()
    u = u - u.mean()
    den = np.sqrt(np.dot(e, e) * np.dot(u, u))
    lags = np.arange(-max_lag, max_lag + 1)
    out = []
    for L in lags:
        if L >= 0:
            out.append(np.dot(e[L:], u[:len(u) - L]) / den)
        else:
            out.append(np.dot(e[:L], u[-L:]) / den)
    return lags, np.array(out)


#: Free-riding ticks a comparison needs: four times the residual tests' 25 lags.
MIN_TICKS = 4 * MAX_LAG


#: level of a calibrated residual verdict: four tests a comparison, each p from an F tail that
#: holds over 40 nominal seeds (benchmarks/lab_calibration.py)
CALIBRATED_LEVEL = 1e-3


def residual_statistics(pred, mask, u):
    """Per channel: the innovations' autocorrelation at lags 1..MAX_LAG and their correlation with
    the input at lags 1..MAX_LAG, and the number of ticks (what the calibrated tests compare)."""
    nu = pred.innovations
    ok = mask & ~np.isnan(nu[:, 0])
    out = {"n": int(np.count_nonzero(ok))}
    for j, ch in enumerate(CHANNELS):
        e = nu[ok, j]
        lags, r = xcorr(e, u[ok])
        out[ch] = (acf(e)[1:], r[lags > 0])
    return out


def effective_dof(null_values):
    """``nu = tr(S)^2 / tr(S^2)`` of the lags' covariance ``S`` (Satterthwaite 1946; Box 1954), from the
    rows ``null_values`` (one per replay): how many independent lags the ``L`` statistics are worth.

    ``tr(S^2)`` of a sample covariance with ``d = m - 1`` degrees of freedom is biased up by ``tr(S)^2 / d``
    (a handful of rows span only ``d`` directions); the unbiased estimate of the population's
    (Bai & Saranadasa 1996, eq. 2.3) is ``d^2 / ((d + 2)(d - 1)) (tr(S^2) - tr(S)^2 / d)``. Clipped
    to ``[1, L]``; with two rows (no estimate) 1, the widest tail."""
    X = np.asarray(null_values, dtype=float)
    m, L = X.shape
    d = m - 1
    D = X - X.mean(axis=0)
    S = D.T @ D / d
    t1 = float(np.trace(S))
    if d < 2 or t1 <= 0:
        return 1.0
    t2 = d * d / ((d + 2.0) * (d - 1.0)) * (float(np.sum(S * S)) - t1 * t1 / d)
    return float(np.clip(t1 * t1 / t2, 1.0, L)) if t2 > 0 else float(L)


def null_distance(value, null_values, n, null_n):
    """``(D, spread, m)``: the squared distance of the statistics ``value`` (one log, ``n`` ticks) from the
    mean of the model's own ``null_values`` (``m`` rows of ``L`` lags, one per replay of ``null_n`` ticks),
    ``D = |x - xbar|^2 / (1/n + 1/(m null_n))``, and the replays' own spread about their mean,
    ``spread = null_n tr(S)`` (``S`` their sample covariance, ``m - 1`` degrees of freedom): the two halves
    of :func:`calibrated_test`, kept apart so that two models' distances can be put on one yardstick
    (:func:`pooled_spread`). None when there are fewer than two rows or they do not scatter."""
    X = np.asarray(null_values, dtype=float)
    m, L = X.shape
    if m < 2:
        return None
    mean = X.mean(axis=0)
    spread = float(np.sum((X - mean) ** 2) / (m - 1.0)) * null_n       # null_n tr(S)
    if spread <= 0:
        return None
    D = float(np.sum((np.asarray(value) - mean) ** 2)) / (1.0 / n + 1.0 / (m * null_n))
    return D, spread, m


def pooled_spread(parts):
    """The null spread of one test pooled over several models' replays (``parts``: their
    :func:`null_distance` triples): ``sum (m_i - 1) spread_i / sum (m_i - 1)``.

    Each model's spread comes from a handful of replays (six: a ``g chi2_{5 nu}``, ~15 % standard
    deviation), and its replays are a random draw that any change of the model, down to rounding,
    redraws (their duties and readings are quantised, so a 1e-15 change of the noise scale moves a
    rounding and the rest of the ride). Two models' distances divided each by its own spread differ by
    that draw as much as by the models: a near-tie decided by chance. On a common yardstick only the
    distances differ, and those are steady where they are large (the log's statistics are the same
    numbers; only the replays' mean moves, by ``spread / m``)."""
    dof = sum(m - 1.0 for _, _, m in parts)
    return sum((m - 1.0) * s for _, s, m in parts) / dof


def calibrated_test(value, null_values, n, null_n):
    """``(Q, p)``: how far the statistics ``value`` (one log, ``n`` ticks) stand from the model's own
    ``null_values`` (one row per replay of ``null_n`` ticks each, ``m`` rows of ``L`` lags).

    On the model's own rides each row scatters about a common mean ``mu`` with a covariance
    ``Sigma / null_n`` (``Sigma``: per tick), the log about the same mean with ``Sigma / n``. The squared
    distance ``D = |x - xbar|^2 / (1/n + 1/(m null_n))`` is then a sum ``sum_j lambda_j chi2_1`` over
    the eigenvalues of ``Sigma``. Neighbouring lags are strongly correlated (the input is held for
    several ticks, the innovations are coloured by the filter), so it is not a chi-squared with ``L``
    degrees of freedom: its tail is heavier. Satterthwaite's approximation ``D ~ g chi2_nu``, ``nu`` from
    :func:`effective_dof`, and the replays' own spread ``null_n tr(S) (m - 1) ~ g chi2_{(m-1) nu}``,
    independent of ``D``, make ``T = D / (null_n tr(S))`` an ``F(nu, (m - 1) nu)``: its upper tail is the
    p-value, and its denominator's few degrees of freedom are what a null known from a handful of
    replays costs. ``Q = L T`` (mean ``L`` on the model's own rides) is the distance on the scale of a
    chi-squared with ``L`` degrees of freedom, in which the lab counts a test's excess."""
    X = np.asarray(null_values, dtype=float)
    m, L = X.shape
    parts = null_distance(value, X, n, null_n)
    if parts is None:
        return float("nan"), float("nan")
    D, spread, _ = parts
    T = D / spread
    nu = effective_dof(X)
    return L * T, float(fdist.sf(T, nu, (m - 1) * nu))


class Comparison(object):
    """Numbers and figures of one model on one log (see the module docstring)."""

    def __init__(self, model, log, pred, mask):
        self.model = model
        self.log = log
        self.prediction = pred
        self.mask = mask
        self.horizons = pred.horizons
        self.fit = {}
        for k in self.horizons:
            yh = pred.yhat[k].copy()
            yh[~mask] = np.nan
            self.fit[k] = fit_percent(pred.y, yh)
        nu = pred.innovations
        ok = mask & ~np.isnan(nu[:, 0])
        self.n = int(np.count_nonzero(ok))
        self.band = Z99 / np.sqrt(max(self.n, 1))
        self.whiteness = {}
        self.xcorr = {}
        u = log.u[ok]
        for j, ch in enumerate(CHANNELS):
            e = nu[ok, j]
            q, p = ljung_box(e)
            self.whiteness[ch] = dict(Q=q, p=p, acf=acf(e), white=p > 0.01)
            lags, r = xcorr(e, u)
            pos = (lags > 0) & (np.abs(r) > self.band)
            self.xcorr[ch] = dict(lags=lags, r=r, independent=not np.any(pos),
                                  peak_lag=int(lags[lags > 0][np.argmax(np.abs(r[lags > 0]))]),
                                  peak=float(np.max(np.abs(r[lags > 0]))))

        self.calibrated = None

    def calibrate(self, null_stats):
        """Judge the residual tests against the model's own replays (``null_stats``: one
        :func:`residual_statistics` per replay): a verdict fails only outside their distribution."""
        mine = residual_statistics(self.prediction, self.mask, self.log.u)
        null_n = float(np.mean([s["n"] for s in null_stats]))
        self.calibrated = {"replays": len(null_stats)}
        for ch in CHANNELS:
            null_a, null_x = [s[ch][0] for s in null_stats], [s[ch][1] for s in null_stats]
            qa, pa = calibrated_test(mine[ch][0], null_a, mine["n"], null_n)
            qx, px = calibrated_test(mine[ch][1], null_x, mine["n"], null_n)
            null_q = [ljung_box_from_acf(s[ch][0], s["n"]) for s in null_stats]
            # the distance and the replays' spread of each test apart, for a common yardstick (pooled_spread)
            self.calibrated[ch] = dict(acf_Q=qa, acf_p=pa, xcorr_Q=qx, xcorr_p=px,
                                       null_Q=(min(null_q), max(null_q)),
                                       acf_parts=null_distance(mine[ch][0], null_a, mine["n"], null_n),
                                       xcorr_parts=null_distance(mine[ch][1], null_x, mine["n"], null_n))
            self.whiteness[ch]["white"] = not (pa <= CALIBRATED_LEVEL)
            self.xcorr[ch]["independent"] = not (px <= CALIBRATED_LEVEL)
        return self

    @property
    def passes(self):
        """Every residual verdict passes."""
        return all(self.whiteness[ch]["white"] and self.xcorr[ch]["independent"] for ch in CHANNELS)

    def fit_table(self):
        """The fit % of each horizon and channel, as text."""
        rows = ["%-28s %10s %10s" % ("prediction (from x[t|t])", "steer %", "gyro %")]
        for k in self.horizons:
            label = "1-step (innovations)" if k == 1 else "%d-step (%.0f ms ahead)" % (k, 1000 * k * self.log.dt_s)
            rows.append("%-28s %10.1f %10.1f" % (label, self.fit[k][0], self.fit[k][1]))
        return "\n".join(rows)

    def summary(self):
        """What ``ev3bike lab compare`` prints: fit table, residual tests, worst windows, log notes."""
        lines = ["model %s on %s (%d free-riding ticks)" % (self.model.name, self.log.source, self.n),
                 FREE_RUN_NOTE, "", self.fit_table(), ""]
        cal = self.calibrated
        if cal:
            lines.append("residual tests against %d rides simulated with this model (its inputs, excitation, "
                         "sensor quantisation and noise): quantised sensors, a Kalman state and the controller "
                         "colour the residuals of any model, so each test asks whether they are coloured as "
                         "this model's own are" % cal["replays"])
        for ch in CHANNELS:
            w = self.whiteness[ch]
            if cal:
                c = cal[ch]
                lines.append("%s innovations' autocorrelation: Ljung-Box Q = %.1f (the model's own rides: %.0f-%.0f); "
                             "against them Q = %.1f, p = %.3g -> %s"
                             % (ch, w["Q"], c["null_Q"][0], c["null_Q"][1], c["acf_Q"], c["acf_p"],
                                "as the model's own (pass)" if w["white"] else
                                "NOT as the model's own (fail): unmodelled dynamics"))
            else:
                lines.append("whiteness of %s innovations: Ljung-Box Q = %.1f (25 lags), p = %.3g -> %s (uncalibrated)"
                             % (ch, w["Q"], w["p"], "white (pass)" if w["white"] else "NOT white (fail)"))
        for ch in CHANNELS:
            x = self.xcorr[ch]
            if cal:
                c = cal[ch]
                lines.append("%s innovation vs input u (positive lags): largest |r| %.3f at lag %d; against the "
                             "model's own rides Q = %.1f, p = %.3g -> %s"
                             % (ch, x["peak"], x["peak_lag"], c["xcorr_Q"], c["xcorr_p"],
                                "as the model's own (pass)" if x["independent"] else
                                "NOT as the model's own (fail): the effect of u is mis-modelled"))
            else:
                lines.append("%s innovation vs input u: largest |r| at a positive lag %.3f (lag %d, band %.3f) -> %s "
                             "(uncalibrated)" % (ch, x["peak"], x["peak_lag"], self.band,
                                                 "independent (pass)" if x["independent"] else "correlated (fail)"))
        lines.append("(negative-lag correlation is the balancing feedback and is not a model error)")
        for w in self.worst_windows():
            lines.append("worst window: %.1f-%.1f s, 10-step error %.1fx the median" % (w[0], w[1], w[2]))
        for note in self.log.warnings:
            lines.append("log: " + note)
        return "\n".join(lines)

    def worst_windows(self, k=10, window_s=1.0, n=3):
        """The ``n`` 1-s windows of the largest k-step error: ``(t0_s, t1_s, times the median window)``."""
        k = k if k in self.horizons else self.horizons[-1]
        e = self.prediction.error(k)
        err = np.nansum(e ** 2 / np.nanvar(self.prediction.y[self.mask], axis=0), axis=1)
        t = self.log.t_s
        ok = self.mask & ~np.isnan(e[:, 0])
        if not np.any(ok):
            return []
        w = np.floor((t - t[ok][0]) / window_s).astype(int)
        vals = []
        for b in np.unique(w[ok]):
            sel = ok & (w == b)
            vals.append((float(t[sel][0]), float(t[sel][-1]) + self.log.dt_s, float(np.mean(err[sel]))))
        med = np.median([v[2] for v in vals])
        vals.sort(key=lambda v: -v[2])
        return [(a, b, e / med if med > 0 else 0.0) for a, b, e in vals[:n]]

    #: The PNGs :meth:`plot` writes, ``<prefix>-<kind>.png``.
    PLOT_KINDS = ("overlay", "residuals", "resid-tests")

    def plot_paths(self, out_dir, prefix=None):
        """The paths :meth:`plot` will write (checked against the output rule before any is written)."""
        prefix = prefix or self.model.name.replace("+", "_")
        return [os.path.join(out_dir, "%s-%s.png" % (prefix, kind)) for kind in self.PLOT_KINDS]

    def figures(self, k=10):
        """``[overlay, residuals, residual tests]``: matplotlib figures (inline in a notebook),
        from :mod:`ev3bike.lab.figures`: measured against the k-step prediction, the k-step residuals
        with the worst 1-s windows shaded, the innovations' autocorrelation and input cross-correlation."""
        from ev3bike.lab.figures import overlay_figure, resid_tests_figure, residual_figure
        k = k if k in self.horizons else self.horizons[-1]
        name = self.model.name
        return [overlay_figure([self], [name], k), residual_figure([self], [name], k), resid_tests_figure(self, name)]

    def plot(self, out_dir, prefix=None, k=10, option="--plots"):
        """Write :meth:`figures` as PNGs (each atomically, ev3bike.outputs); returns their paths."""
        from ev3bike.outputs import atomic_path, make_folder
        make_folder(out_dir, option)
        paths = []
        for fig, p in zip(self.figures(k), self.plot_paths(out_dir, prefix)):
            with atomic_path(p, option) as tmp:
                fig.savefig(tmp, dpi=90, format="png")
            paths.append(p)
        return paths

    def __repr__(self):
        return self.summary()


def ljung_box_from_acf(r, n):
    L = len(r)
    return float(n * (n + 2) * np.sum(np.asarray(r) ** 2 / (n - np.arange(1, L + 1))))


def free_mask(log, burn_in=50):
    mask = np.zeros(len(log), dtype=bool)
    for a, b in log.segments():
        mask[a + min(burn_in, (b - a) // 2):b] = True
    return mask


def compare(log, model, horizons=HORIZONS, burn_in=50, calibrate=True):
    """Compare ``model`` with ``log`` (module docstring); the free-riding ticks only.

    ``calibrate``: judge the residual tests against rides simulated with ``model``
    (:mod:`ev3bike.lab.replay`) rather than against white noise, which quantised sensors and a
    Kalman state never give."""
    from ev3bike.errors import UserError
    segs = log.segments()
    if not segs:
        raise UserError("%s: no free-riding segment (phase run with the kickstand up) to compare" % log.source)
    pred = predict(log, model, horizons)
    mask = np.zeros(len(log), dtype=bool)
    for a, b in segs:
        mask[a + min(burn_in, (b - a) // 2):b] = True
    n = int(np.count_nonzero(mask & ~np.isnan(pred.innovations[:, 0])))
    if n < MIN_TICKS:
        # A short ride (one that fell early): the residual tests need more lags than it has ticks.
        raise UserError("%s: too little free riding to compare (%d free-riding ticks with a prediction, "
                        "need at least %d)" % (log.source, n, MIN_TICKS))
    c = Comparison(model, log, pred, mask)
    if calibrate:
        from ev3bike.lab.replay import replays
        runs = replays(log, model)
        stats = [residual_statistics(predict(r, model, (1,)), free_mask(r, burn_in), r.u) for r in runs]
        if len(stats) >= 2:
            c.calibrate(stats)
    return c
