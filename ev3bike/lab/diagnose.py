"""Where a model fails on a log, and which physical effect it is missing.

1. **Locate.** The model's k-step errors (k = 10 ticks) over time, in 1-s
   windows (the worst marked), and against operating conditions: steer-rate
   reversals, small |u|, saturated duty, speed, battery voltage, time since
   start. Each condition gets the ratio of the mean squared error inside it to
   the error outside it.
2. **Explain.** Every effect of the library that the model does not already
   have is added in turn, its parameter fitted on the *fit* part of the log
   (even 5-s blocks of every free-riding segment) and the model scored on the
   *held-out* part (the odd blocks), which the fit never saw. The fit minimises
   the 1- and 2-step prediction errors (a prediction-error method: unbiased in
   closed loop, see ``FIT_HORIZONS``); the score is the k-step error relative to
   the model's own, averaged over horizons (5, 10, 25 ticks) and both channels
   (steer encoder, gyro): ``E = mean_{k, c} MSE_cand(k, c) / MSE_model(k, c)``
   (1 = no change).
3. **Decide.** Candidates are ranked by held-out reduction ``1 - E_test`` minus
   a penalty of 0.02 per parameter (an extra logged signal an effect reads, as
   the battery voltage, counts as half a one: with a steady voltage the battery
   effect ties with a gain error, and the simpler explanation wins). The verdict names the best one only if its
   held-out reduction is at least 15 % *and* its parameter is more than three
   standard errors from the value at which the effect vanishes; otherwise it
   says there is no significant missing effect. The standard error comes from
   a sandwich (Gauss-Newton) estimate with the per-tick scores summed over
   1-s blocks, because k-step errors of neighbouring ticks are correlated.
"""
import warnings

import numpy as np
from scipy.optimize import minimize_scalar

from ev3bike.lab.predict import predict
from ev3bike.physics.effects import EFFECTS

SCORE_HORIZONS = (5, 10, 25)
#: Parameters are fitted on 1- and 2-step errors: the runtime's u[t+1] depends on measurements up
#: to t only (it uses the predictor x[t+1|t]), so within two steps no future input carries the
#: disturbance the controller reacted to. Longer horizons are biased in closed loop (on a nominal
#: ride they pull an actuator gain to ~0.8); they are used to score, not to fit.
FIT_HORIZONS = (1, 2)
BURN_IN_TICKS = 50
BLOCK_S = 5.0
MIN_REDUCTION = 0.15
MIN_Z = 3.0
PENALTY_PER_PARAM = 0.02
#: A model with steer play is predicted by integrating the physics plant from each start tick;
#: in the diagnosis from at most ~2 minutes of them (every m-th 5-s block of a longer log). The
#: mean error and its block-summed sandwich standard error estimate the same numbers
#: (neighbouring starts are correlated), and the 10-minute benchmark stays under its 30 s.
PLANT_STARTS = 12000


def split_masks(log, block_s=BLOCK_S, burn_in=BURN_IN_TICKS):
    """(fit, test, scored): boolean masks over ticks (the tick being predicted)."""
    n = len(log)
    fit = np.zeros(n, dtype=bool)
    test = np.zeros(n, dtype=bool)
    t = log.t_s
    for a, b in log.segments():
        idx = np.arange(a + burn_in, b)
        if not len(idx):
            continue
        block = np.floor((t[idx] - t[a]) / block_s).astype(int)
        fit[idx[block % 2 == 0]] = True
        test[idx[block % 2 == 1]] = True
    return fit, test, fit | test


def _stack_errors(pred, mask, horizons):
    """Per-(horizon, channel) error columns over ``mask`` where every horizon has a prediction."""
    ok = mask.copy()
    for k in horizons:
        ok &= ~np.isnan(pred.yhat[k][:, 0])
    return ok, np.stack([pred.error(k)[ok] for k in horizons], axis=1)   # (n, H, 2)


class ErrorScale(object):
    """The reference model's MSE per horizon and channel on a mask: the units of E."""

    def __init__(self, pred, mask, horizons=SCORE_HORIZONS):
        self.horizons = horizons
        ok, e = _stack_errors(pred, mask, horizons)
        self.mse = np.mean(e ** 2, axis=0)           # (H, 2)
        self.mask = mask

    def relative(self, pred, mask=None):
        """``E``: the mean over horizons and channels of ``pred``'s MSE relative to this scale (1 = the same)."""
        mask = self.mask if mask is None else mask
        ok, e = _stack_errors(pred, mask, self.horizons)
        return float(np.mean(np.mean(e ** 2, axis=0) / self.mse))

    def residuals(self, pred, mask=None):
        """Normalised residual vector (n, H*2) and the tick index of each row."""
        mask = self.mask if mask is None else mask
        ok, e = _stack_errors(pred, mask, self.horizons)
        r = e / np.sqrt(self.mse)[None]
        return np.nonzero(ok)[0], r.reshape(len(r), -1)


class EffectFit(object):
    """One candidate: the effect fitted, its uncertainty and its held-out score."""

    def __init__(self, name, effect, param, value, stderr, fit_error, test_error, n_params, null=None):
        # an effect that reads an extra logged signal (the battery voltage) pays half a parameter
        # for it: with a steady voltage it ties with the simpler gain error, which then wins
        n_params = n_params + 0.5 * len(getattr(type(effect), "extra_signals", ()))
        self.name = name
        self.effect = effect
        self.param = param
        self.value = value
        self.stderr = stderr
        self.fit_error = fit_error
        self.test_error = test_error
        self.n_params = n_params
        self.reduction = 1.0 - test_error
        self.score = self.reduction - PENALTY_PER_PARAM * n_params
        null = type(effect).null.get(param) if null is None else null
        self.null = null
        if null is None:
            self.z = float("inf") if stderr > 0 else 0.0
        else:
            self.z = abs(value - null) / stderr if stderr > 0 else (float("inf") if value != null else 0.0)
        self.significant = self.reduction >= MIN_REDUCTION and self.z > MIN_Z

    @property
    def unit(self):
        return self.effect.param(self.param).unit

    def describe(self):
        """``"deadzone width = 0.0788 +- 0.0023 duty fraction"``."""
        return "%s %s = %.4g +- %.2g %s" % (self.name, self.param, self.value, self.stderr, self.unit)

    def __repr__(self):
        return "EffectFit(%s, held-out reduction %.1f %%)" % (self.describe(), 100 * self.reduction)


def fit_effect(log, model, name, fit_mask, test_mask, scale_fit, scale_test, grid=9):
    """Fit the one parameter of effect ``name`` added to ``model`` on ``fit_mask``; score on ``test_mask``."""
    cls = EFFECTS[name]
    spec = cls.parameters[0]
    lo, hi = cls.search[spec.name]
    dt = log.dt_s

    def model_at(v):
        return model.with_effect(cls(**{spec.name: float(v)}))

    def cost(v):
        m = model_at(v)
        return scale_fit.relative(predict(log, m, FIT_HORIZONS, plant_starts=PLANT_STARTS))

    xs = np.linspace(lo, hi, grid)
    cs = [cost(x) for x in xs]
    i = int(np.argmin(cs))
    a, b = xs[max(i - 1, 0)], xs[min(i + 1, grid - 1)]
    res = minimize_scalar(cost, bounds=(a, b), method="bounded",
                          options={"xatol": (hi - lo) * 5e-4, "maxiter": 12})
    best, best_cost = (res.x, res.fun) if res.fun <= cs[i] else (xs[i], cs[i])
    stderr = _stderr(log, model_at, best, (hi - lo) * cls.stderr_step, scale_fit, (spec.lower, spec.upper))
    m = model_at(best)
    test_error = scale_test.relative(predict(log, m, SCORE_HORIZONS, plant_starts=PLANT_STARTS))
    effect = cls(**{spec.name: float(best)})
    return EffectFit(name, effect, spec.name, float(best), stderr, float(best_cost), test_error,
                     len(cls.parameters), null=effect.null_value(spec.name, model.speed_mps))


def _stderr(log, model_at, v, h, scale, bounds, block_ticks=100):
    """Sandwich standard error of a one-parameter fit, per-tick scores summed over 1-s blocks."""
    a, b = max(v - h, bounds[0]), min(v + h, bounds[1])
    idx, r0 = scale.residuals(predict(log, model_at(v), FIT_HORIZONS, plant_starts=PLANT_STARTS))
    ia, ra = scale.residuals(predict(log, model_at(a), FIT_HORIZONS, plant_starts=PLANT_STARTS))
    ib, rb = scale.residuals(predict(log, model_at(b), FIT_HORIZONS, plant_starts=PLANT_STARTS))
    if not (len(ia) == len(idx) == len(ib)):
        # the three predicted different ticks (steer play switched on at one of them): the common ones
        common = np.intersect1d(np.intersect1d(idx, ia), ib)
        r0, ra, rb = (r[np.isin(i, common)] for r, i in ((r0, idx), (ra, ia), (rb, ib)))
        idx = common
    d = (rb - ra) / (b - a)
    H = float(np.sum(d * d))
    if H <= 0:
        return float("inf")
    s = np.sum(d * r0, axis=1)
    blocks = idx // block_ticks
    S = float(np.sum(np.bincount(blocks - blocks.min(), weights=s) ** 2))
    return float(np.sqrt(S) / H)


def _windows(t, err, mask, window_s=1.0, worst=3):
    ok = mask & np.isfinite(err)
    if not np.any(ok):
        return []
    w = np.floor((t - t[ok][0]) / window_s).astype(int)
    out = []
    for b in np.unique(w[ok]):
        sel = ok & (w == b)
        if np.count_nonzero(sel) >= 10:
            out.append((float(t[sel][0]), float(t[sel][-1]), float(np.mean(err[sel]))))
    med = np.median([o[2] for o in out]) if out else 1.0
    out.sort(key=lambda o: -o[2])
    return [dict(t0_s=a, t1_s=b, error=e, ratio_to_median=e / med if med > 0 else float("inf"))
            for a, b, e in out[:worst]]


def conditions(log, pred, mask, k=10):
    """Mean normalised squared k-step error inside each operating condition vs outside."""
    e = pred.error(k)
    scale = np.nanmean(e[mask] ** 2, axis=0)
    err = np.sum(e ** 2 / scale, axis=1) / 2.0      # 1 on average
    xf = pred.xfilt
    rate = np.nan_to_num(xf[:, 3])
    rev = np.zeros(len(log), dtype=bool)
    flips = np.nonzero(np.diff(np.sign(rate)) != 0)[0] + 1
    for f in flips:
        rev[f:f + 10] = True
    u = log.u
    t = log.t_s
    seg_start = min(a for a, b in log.segments()) if log.segments() else 0
    ok = mask & np.isfinite(err)
    med = lambda x: np.median(x[ok]) if np.any(ok) else 0.0
    since = t - t[seg_start]
    conds = [
        ("steer-rate reversal (0.1 s after)", rev),
        ("small |u| < 0.05", np.abs(u) < 0.05),
        ("saturated duty (|u| >= 1)", np.abs(log["steer_pct"]) >= 100),
        ("speed above median", log.speed_mps > med(log.speed_mps)),
        ("battery below median", log.battery_v < med(log.battery_v)),
        ("last third of the ride", since > 2.0 / 3.0 * np.max(since[ok]) if np.any(ok) else since > 0),
    ]
    out = []
    for label, c in conds:
        inside, outside = ok & c, ok & ~c
        if np.count_nonzero(inside) < 20 or np.count_nonzero(outside) < 20:
            out.append(dict(condition=label, share=float(np.mean(c[ok])) if np.any(ok) else 0.0, ratio=None))
            continue
        out.append(dict(condition=label, share=float(np.mean(c[ok])),
                        ratio=float(np.mean(err[inside]) / np.mean(err[outside]))))
    return out, err


def finite(value, fmt):
    """``fmt % value``, or "n/a" for an infinite or undefined number (no sentinel shown to a user)."""
    return fmt % value if np.isfinite(value) else "n/a"


#: a condition true on more of the ticks than this says nothing about where the error is
MAX_CONDITION_SHARE = 0.9


def telling_conditions(conds):
    """``(shown, universal)``: the conditions worth showing, and those true on nearly every tick."""
    universal = [c for c in conds if c["share"] > MAX_CONDITION_SHARE]
    return [c for c in conds if c not in universal], universal


class Diagnosis(object):
    """What :func:`diagnose` found: ``ranking`` (best first), ``best`` or None, ``verdict`` text."""

    def __init__(self, model, log, ranking, windows, conditions, pred):
        self.model = model
        self.log = log
        self.ranking = ranking
        self.windows = windows
        self.conditions = conditions
        self.prediction = pred
        sig = [f for f in ranking if f.significant]
        self.best = sig[0] if sig else None

    @property
    def found(self):
        return self.best is not None

    @property
    def verdict(self):
        if self.best is None:
            top = self.ranking[0] if self.ranking else None
            extra = ""
            if top is not None:
                extra = (" (best candidate %s: held-out error %+.1f %%, %.1f standard errors from none)"
                         % (top.name, -100 * top.reduction, top.z))
            return "no significant missing effect" + extra
        b = self.best
        text = ("missing effect: %s (%s), %s = %.4g +- %.2g %s; held-out k-step error falls by %.0f %%. %s"
                % (b.name, b.effect.title, b.param, b.value, b.stderr, b.unit, 100 * b.reduction,
                   b.effect.story.split(". ")[0] + "."))
        close = [f for f in self.ranking[1:] if f.significant and f.reduction > b.reduction - 0.05]
        if close:
            text += (" Nearly as good: %s; more varied data would separate them."
                     % ", ".join("%s (%.0f %%)" % (f.name, 100 * f.reduction) for f in close))
        return text

    def __repr__(self):
        return self.summary()

    def summary(self):
        """What ``ev3bike lab diagnose`` prints: where the error is, the candidates, the verdict."""
        lines = ["diagnosis of %s against %s" % (self.model.name, self.log.source),
                 "(k-step errors from a Kalman-estimated state; a free-run simulation is no test for "
                 "this open-loop unstable bike)", "", "where the 10-step error concentrates:"]
        for w in self.windows:
            lines.append("  window %.1f-%.1f s: %.1fx the median window" % (w["t0_s"], w["t1_s"], w["ratio_to_median"]))
        shown, universal = telling_conditions(self.conditions)
        for c in shown:
            r = "n/a (too few ticks)" if c["ratio"] is None else "%.2fx the error elsewhere" % c["ratio"]
            lines.append("  %-36s %4.0f %% of ticks: %s" % (c["condition"], 100 * c["share"], r))
        if universal:
            lines.append("  (not a condition, true on nearly every tick: %s)"
                         % ", ".join("%s %.0f %%" % (c["condition"], 100 * c["share"]) for c in universal))
        lines += ["", "candidates: parameter fitted on the 1-2-step errors of the even 5-s blocks; "
                      "k-step error (5, 10, 25 ticks) scored on the odd blocks; z = standard errors from none",
                  "  %-11s %-34s %9s %9s %6s" % ("effect", "fitted parameter", "fit 1-2", "held-out", "z")]
        for f in self.ranking:
            lines.append("  %-11s %-34s %+8.1f%% %+8.1f%% %6s%s" % (
                f.name, "%s = %.4g +- %s %s" % (f.param, f.value, finite(f.stderr, "%.2g"), f.unit),
                -100 * (1 - f.fit_error), -100 * f.reduction, finite(f.z, "%.1f"), " *" if f.significant else ""))
        lines += ["", "verdict: " + self.verdict]
        return "\n".join(lines)


def error_scales(log, base, fit_mask, test_mask):
    """``(scale_fit, scale_test)``: the reference model's :class:`ErrorScale` on the fit and held-out
    blocks; UserError when a block has no complete prediction to score (diagnose and lab add)."""
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # an empty mask: refused just below
        scale_fit = ErrorScale(base, fit_mask, FIT_HORIZONS)
        scale_test = ErrorScale(base, test_mask, SCORE_HORIZONS)
    if not (np.all(np.isfinite(scale_fit.mse)) and np.all(np.isfinite(scale_test.mse))
            and np.all(scale_fit.mse > 0) and np.all(scale_test.mse > 0)):
        # A short ride leaves the held-out blocks without a single complete 25-step prediction:
        # every score would be NaN and "no significant missing effect" a verdict on nothing.
        from ev3bike.errors import UserError
        raise UserError("%s: too little free riding to score %d-step predictions on held-out blocks "
                        "(ride longer with the kickstand up, e.g. python3 -m ev3bike --once --obstacle-m none "
                        "--time-limit 40 --excitation prbs:amplitude=0.1)" % (log.source, max(SCORE_HORIZONS)))
    return scale_fit, scale_test


def diagnose(log, model, effects=None, progress=None):
    """Locate the errors of ``model`` on ``log`` and rank the missing effects (module docstring)."""
    fit_mask, test_mask, scored = split_masks(log)
    if not np.any(fit_mask) or not np.any(test_mask):
        from ev3bike.errors import UserError
        raise UserError("%s: too little free riding (need at least two 5-s blocks with the kickstand up)"
                        % log.source)
    base = predict(log, model, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
    scale_fit, scale_test = error_scales(log, base, fit_mask, test_mask)
    have = set(model.effect_names())
    names = [n for n in (effects or EFFECTS) if n not in have]
    ranking = []
    for n in names:
        if progress:
            progress(n)
        ranking.append(fit_effect(log, model, n, fit_mask, test_mask, scale_fit, scale_test))
    ranking.sort(key=lambda f: -f.score)
    conds, err = conditions(log, base, scored)
    windows = _windows(log.t_s, err, scored)
    return Diagnosis(model, log, ranking, windows, conds, base)
