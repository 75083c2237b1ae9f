"""Where a model fails on a log, and which physical effect it is missing.

1. **Locate.** The model's k-step errors (k = 10 ticks) over time, in 1-s
   windows (the worst marked), and against operating conditions: steer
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

from ev3bike.lab.paramfit import fit_parameter, groups, parameter_names
from ev3bike.lab.predict import predict, predict_many
from ev3bike.physics.corrections import PARAMETERS
from ev3bike.physics.effectbase import PlayEffect
from ev3bike.physics.effects import EFFECTS
from ev3bike.physics.params import params_key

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


def stack_errors(pred, mask, horizons):
    """Per-(horizon, channel) error columns over ``mask`` where every horizon has a prediction."""
    ok = mask.copy()
    for k in horizons:
        ok &= ~np.isnan(pred.yhat[k][:, 0])
    return ok, np.stack([pred.error(k)[ok] for k in horizons], axis=1)   # (n, H, 2)


class ErrorScale(object):
    """The reference model's MSE per horizon and channel on a mask: the units of E."""

    def __init__(self, pred, mask, horizons=SCORE_HORIZONS):
        self.horizons = horizons
        ok, e = stack_errors(pred, mask, horizons)
        self.mse = np.mean(e ** 2, axis=0)           # (H, 2)
        self.mask = mask

    def relative(self, pred, mask=None):
        """``E``: the mean over horizons and channels of ``pred``'s MSE relative to this scale (1 = the same)."""
        mask = self.mask if mask is None else mask
        ok, e = stack_errors(pred, mask, self.horizons)
        return float(np.mean(np.mean(e ** 2, axis=0) / self.mse))

    def blocks(self, pred, block_ticks=100):
        """``(block ids, relative error of each block)``: E over 1-s blocks of the mask (tick // 100)."""
        ok, e = stack_errors(pred, self.mask, self.horizons)
        idx = np.nonzero(ok)[0]
        per_tick = np.mean(e ** 2 / self.mse[None], axis=(1, 2))
        ids, inv = np.unique(idx // block_ticks, return_inverse=True)
        return ids, np.bincount(inv, per_tick) / np.bincount(inv)

    def residuals(self, pred, mask=None):
        """Normalised residual vector (n, H*2) and the tick index of each row."""
        mask = self.mask if mask is None else mask
        ok, e = stack_errors(pred, mask, self.horizons)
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

    kind = "effect"
    #: False when the fitted value contradicts what the log measures (a speed far from the logged one)
    plausible = True
    #: why an effect that takes error off is not the finding (its size, or where its error goes), or None
    why_not = None

    @property
    def unit(self):
        return self.effect.param(self.param).unit

    @property
    def title(self):
        return self.effect.title

    def physics(self):
        text = "%s (%s), %s = %.4g +- %.2g %s" % (self.name, self.effect.title, self.param, self.value,
                                                 self.stderr, self.unit)
        for p in PARAMETERS.values():
            if p.equivalent_effect == self.name:
                text += " (in the bike file: %s x%.3g, the same physics: %s)" % (
                    p.title, self.value, p.meaning(self.value))
        return text

    def explain(self, held_out_note):
        return "missing effect: %s; %s. %s" % (self.physics(), held_out_note,
                                               self.effect.story.split(". ")[0] + ".")

    def describe(self):
        """``"deadzone width = 0.0788 +- 0.0023 duty fraction"``."""
        return "%s %s = %.4g +- %.2g %s" % (self.name, self.param, self.value, self.stderr, self.unit)

    def __repr__(self):
        return "EffectFit(%s, held-out reduction %.1f %%)" % (self.describe(), 100 * self.reduction)


#: the scalar search's tolerance, as a share of the effect's search range
FIT_XATOL = 5e-4


def fit_effect(log, model, name, fit_mask, test_mask, scale_fit, scale_test, grid=9, scored=True):
    """Fit the one parameter of effect ``name`` added to ``model`` on ``fit_mask``; score on ``test_mask``.

    ``scored=False``: the fitted value only (its standard error and held-out error NaN): a refit whose
    size is all that is used (:func:`refitted`) skips the three predictions around the value and the
    held-out one (on a model with steer play a play-filter batch and a 25-tick run of the plant)."""
    cls = EFFECTS[name]
    spec = cls.parameters[0]
    lo, hi = cls.search[spec.name]
    dt = log.dt_s

    def model_at(v):
        return model.with_effect(cls(**{spec.name: float(v)}))

    def cost(v):
        m = model_at(v)
        return scale_fit.relative(predict(log, m, FIT_HORIZONS, plant_starts=PLANT_STARTS))

    def costs(values):
        # the predictions in one batch (the play filters of a play's widths run together)
        return [scale_fit.relative(p) for p in predict_many(log, [model_at(x) for x in values], FIT_HORIZONS,
                                                            plant_starts=PLANT_STARTS)]

    xs = np.linspace(lo, hi, grid)
    cs = costs(xs)
    i = int(np.argmin(cs))
    a, b = xs[max(i - 1, 0)], xs[min(i + 1, grid - 1)]
    if issubclass(cls, PlayEffect):
        best, best_cost = refined_on_grids(costs, a, b, xs[i], cs[i], (hi - lo) * FIT_XATOL, grid)
    else:
        res = minimize_scalar(cost, bounds=(a, b), method="bounded",
                              options={"xatol": (hi - lo) * FIT_XATOL, "maxiter": 12})
        best, best_cost = (res.x, res.fun) if res.fun <= cs[i] else (xs[i], cs[i])
    if scored:
        stderr, pred = _stderr(log, model_at, best, (hi - lo) * cls.stderr_step, scale_fit, (spec.lower, spec.upper),
                               also=SCORE_HORIZONS)
        test_error = scale_test.relative(pred)
    else:
        stderr = test_error = float("nan")
    m = model_at(best)
    effect = cls(**{spec.name: float(best)})
    f = EffectFit(name, effect, spec.name, float(best), stderr, float(best_cost), test_error,
                  len(cls.parameters), null=effect.null_value(spec.name, model.speed_mps))
    f.test_blocks = scale_test.blocks(pred) if scored else None
    f.model = m
    return f


def refined_on_grids(costs, a, b, best, best_cost, xatol, grid):
    """``(value, cost)``: the least of ``costs`` (a list of values -> their costs) on ``[a, b]``, by grids of
    ``grid`` points, each over the two grid steps about the last one's least, until a step is under
    ``xatol``.

    Why, for an effect whose k-step runs step the plant (steer play): a batch of candidates costs about
    what one does (:func:`ev3bike.lab.predict.predict_many` runs their play filters as one numpy batch,
    whose Python loop over the ticks is the cost), so three rounds of nine (to a step of 1/512 of the search
    from a first grid's 1/8; a fourth would start under ``xatol``) cost about three of a bounded Brent
    search's up to twelve one-at-a-time. The last step is then up to ~4x ``xatol``, not under it."""
    while (b - a) / (grid - 1) > xatol:
        xs = np.linspace(a, b, grid)
        cs = costs(xs)
        i = int(np.argmin(cs))
        if cs[i] < best_cost:
            best, best_cost = xs[i], cs[i]
        a, b = xs[max(i - 1, 0)], xs[min(i + 1, grid - 1)]
    return float(best), float(best_cost)


def separation(f, g):
    """How many standard errors ``f``'s held-out error is below ``g``'s: the paired difference over
    the 1-s held-out blocks both predict (neighbouring blocks are treated as independent)."""
    (ia, a), (ib, b) = f.test_blocks, g.test_blocks
    common, xa, xb = np.intersect1d(ia, ib, return_indices=True)
    if len(common) < 3:
        return 0.0
    d = b[xb] - a[xa]
    sd = float(np.std(d, ddof=1))
    if sd <= 0:
        return float("inf") if np.mean(d) > 0 else 0.0
    return float(np.mean(d) / (sd / np.sqrt(len(d))))


def sandwich_stderr(idx, r0, d, block_ticks=100):
    """Gauss-Newton sandwich standard error of a one-parameter fit: residuals ``r0`` (n, m) at the fit,
    their derivative ``d`` by the parameter, per-tick scores summed over blocks of ``block_ticks``
    (``idx``: the tick of each row), because k-step errors of neighbouring ticks are correlated."""
    H = float(np.sum(d * d))
    if H <= 0:
        return float("inf")
    s = np.sum(d * r0, axis=1)
    blocks = idx // block_ticks
    S = float(np.sum(np.bincount(blocks - blocks.min(), weights=s) ** 2))
    return float(np.sqrt(S) / H)


def _stderr(log, model_at, v, h, scale, bounds, block_ticks=100, also=()):
    """Sandwich standard error of a one-parameter fit, per-tick scores summed over 1-s blocks, and the
    prediction at ``v`` for the horizons ``also`` (the four predictions run as one batch)."""
    a, b = max(v - h, bounds[0]), min(v + h, bounds[1])
    pv, pa, pb, p_also = predict_many(log, [model_at(v), model_at(a), model_at(b), model_at(v)],
                                      [FIT_HORIZONS, FIT_HORIZONS, FIT_HORIZONS, tuple(also) or FIT_HORIZONS],
                                      plant_starts=PLANT_STARTS)
    idx, r0 = scale.residuals(pv)
    ia, ra = scale.residuals(pa)
    ib, rb = scale.residuals(pb)
    if not (len(ia) == len(idx) == len(ib)):
        # the three predicted different ticks (steer play switched on at one of them): the common ones
        common = np.intersect1d(np.intersect1d(idx, ia), ib)
        r0, ra, rb = (r[np.isin(i, common)] for r, i in ((r0, idx), (ra, ia), (rb, ib)))
        idx = common
    return sandwich_stderr(idx, r0, (rb - ra) / (b - a), block_ticks), p_also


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


#: a steer reversal is a turn back by this many encoder counts: more than the encoder's flicker
REVERSAL_COUNTS = 2


def steer_turns(angle, hysteresis):
    """The ticks where the steer turns back: each extreme of ``angle`` (the encoder's reading) that the
    angle then leaves by at least ``hysteresis`` in the other direction (a zig-zag filter; its extreme
    is where the motion reverses). The sign of an estimated steer rate changes on most ticks of a
    balancing bike (its noise, 90-100 % of the ticks within 0.1 s of a change): a turn of a whole
    encoder count and more, back and forth, is one the steer made."""
    a = np.asarray(angle, dtype=float)
    if len(a) < 2:
        return []
    changes = np.r_[0, np.nonzero(np.diff(a))[0] + 1]       # the encoder's reading moves there only
    turns = []
    direction = 0
    ext_i = 0
    for i in changes.tolist():
        v = a[i]
        if direction == 0:
            if abs(v - a[0]) >= hysteresis:
                direction = 1 if v > a[0] else -1
                ext_i = i
        elif (v - a[ext_i]) * direction > 0:
            ext_i = i                                   # further the same way: a new extreme
        elif abs(v - a[ext_i]) >= hysteresis:
            turns.append(ext_i)
            direction = -direction
            ext_i = i
    return turns


def conditions(log, pred, mask, k=10):
    """Mean normalised squared k-step error inside each operating condition vs outside."""
    e = pred.error(k)
    scale = np.nanmean(e[mask] ** 2, axis=0)
    err = np.sum(e ** 2 / scale, axis=1) / 2.0      # 1 on average
    rev = np.zeros(len(log), dtype=bool)
    hysteresis = REVERSAL_COUNTS * pred.model.params.sensors.encoder_resolution_deg
    for f in steer_turns(log["steer_deg"], hysteresis):
        rev[f:f + 10] = True
    u = log.u
    t = log.t_s
    seg_start = min(a for a, b in log.segments()) if log.segments() else 0
    ok = mask & np.isfinite(err)
    med = lambda x: np.median(x[ok]) if np.any(ok) else 0.0
    since = t - t[seg_start]
    conds = [
        ("steer reversal (0.1 s after a turn back by %g deg)" % hysteresis, rev),
        ("small |u| < 0.05", np.abs(u) < 0.05),
        ("saturated duty (|u| >= 1)", np.abs(log["steer_pct"]) >= 100),
        ("speed above median", log.speed_mps > med(log.speed_mps)),
        ("battery below median", log.battery_v < med(log.battery_v)),
        ("last third of the ride", since > 2.0 / 3.0 * np.max(since[ok]) if np.any(ok) else since > 0),
        ("large steer angle (top quarter of |steer|)", _top_quarter(np.abs(log.steer_rad - np.median(log.steer_rad[ok]))
                                                                    if np.any(ok) else log.steer_rad, ok)),
        ("fast lean rate (top quarter of |gyro|)", _top_quarter(np.abs(pred.y[:, 1]), ok)),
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


def _top_quarter(x, ok):
    x = np.nan_to_num(np.asarray(x, dtype=float))
    return x > (np.percentile(x[ok], 75) if np.any(ok) else np.inf)


#: a model is worse than its own rides when a calibrated residual test has p below this
UNEXPLAINED_P = 1e-3
#: a candidate is a finding when the residual tests' excess over the model's own rides falls to this
#: share of the model's without it (or every test passes); what remains is for the next diagnosis
EXPLAIN_SHARE = 0.5
#: frequency bands (Hz) of the innovations' spectrum compared with the replays'
BANDS_HZ = ((0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, 15.0), (15.0, 50.0))

#: condition -> the kind of effect that leaves its error there
KIND_OF_CONDITION = {
    "large steer angle": "a torque that depends on the steer angle (a spring or cable on the fork, the "
                         "fork's geometry at large angles, a bearing that binds off centre)",
    "fast lean rate": "something that grows with the lean rate (a gyro that is not linear, friction or "
                      "play about the lean axis)",
    "steer reversal": "something that acts where the steer turns back (friction or play of another "
                           "form than the library's)",
    "small |u|": "a nonlinearity of the steer drive at small duties",
    "saturated duty": "a limit of the steer drive",
    "speed above median": "a dependence on the speed the model lacks",
    "battery below median": "a dependence on the battery voltage",
    "last third of the ride": "a drift over the ride (temperature, battery, a loosening part)",
}


def band_excess(log, pred, mask, null_preds):
    """Per channel: the band (Hz) where the one-step errors' share of power most exceeds the replays',
    and the ratio (the noise level is matched, so the shape of the spectrum is what differs)."""
    from scipy.signal import welch
    out = {}
    fs = 1.0 / log.dt_s

    def shares(p, m, j):
        e = p.innovations[:, j]
        ok = m & np.isfinite(e)
        f, P = welch(e[ok], fs=fs, nperseg=min(256, int(np.count_nonzero(ok))))
        total = np.sum(P)
        return np.array([np.sum(P[(f >= a) & (f < b)]) / total for a, b in BANDS_HZ])

    for j, ch in enumerate(("steer", "gyro")):
        mine = shares(pred, mask, j)
        null = np.mean([shares(p, m, j) for p, m in null_preds], axis=0)
        ratio = mine / np.maximum(null, 1e-12)
        i = int(np.argmax(ratio))
        out[ch] = dict(band_hz=BANDS_HZ[i], ratio=float(ratio[i]))
    return out


def worse_than_null(log, model, base=None):
    """``(failing, null_preds, parts)``: the calibrated residual tests (:meth:`ev3bike.lab.compare.Comparison.calibrate`)
    that ``model`` fails on ``log`` at ``UNEXPLAINED_P``, as ``(channel, test, p)``, its replays' predictions,
    and per ``(channel, test)`` the test's distance from the replays and their spread
    (:func:`ev3bike.lab.compare.null_distance`; None where the replays do not scatter), from which
    :func:`excess_on_one_yardstick` compares models."""
    from ev3bike.lab.compare import CHANNELS, Comparison, free_mask, residual_statistics
    from ev3bike.lab.replay import replays
    runs = replays(log, model)
    if len(runs) < 2:
        return [], [], {}
    base = predict(log, model, (1,)) if base is None else base
    # each replay against the model's effects refitted on it, as they were fitted on the log (refitted)
    null_preds = [(predict(r, refitted(r, model), (1,)), free_mask(r)) for r in runs]
    c = Comparison(model, log, base, free_mask(log)).calibrate(
        [residual_statistics(p, m, r.u) for (p, m), r in zip(null_preds, runs)])
    failing = []
    parts = {}
    for ch in CHANNELS:
        cal = c.calibrated[ch]
        for test, label in (("acf", "autocorrelation"), ("xcorr", "correlation with the input")):
            if cal[test + "_p"] < UNEXPLAINED_P:
                failing.append((ch, label, cal[test + "_p"]))
            parts[ch, test] = cal[test + "_parts"]
    return failing, null_preds, parts


def excess_on_one_yardstick(*parts):
    """Per model (``parts``: :func:`worse_than_null`'s third item of each), per channel: its residual
    tests' excess over the model's own rides, ``Q - MAX_LAG`` where positive, summed over the channel's
    tests, with ``Q = MAX_LAG D / spread`` and each test's ``spread`` pooled over every model's replays
    (:func:`ev3bike.lab.compare.pooled_spread`).

    Whether a candidate leaves a channel worse than the model without it is a comparison of two
    distances; each measured against its own six replays it is decided by their draw as much as by the
    models (a dead zone + gyro drift ride: the nominal model's steer excess 32 500-40 500 over eight
    draws of its replays, the model with the dead zone's 22 300-35 100, its distances 14 % smaller on
    every draw), and rounding redraws them. A test without a yardstick (replays that do not scatter)
    counts for none."""
    from ev3bike.lab.compare import MAX_LAG, pooled_spread
    keys = set()
    for p in parts:
        keys |= set(p)
    out = [dict() for _ in parts]
    for ch, test in sorted(keys):
        got = [p.get((ch, test)) for p in parts]
        if any(g is None for g in got):
            continue
        spread = pooled_spread(got)
        for o, (D, _, _) in zip(out, got):
            o[ch] = o.get(ch, 0.0) + max(MAX_LAG * D / spread - MAX_LAG, 0.0)
    return out


def unexplained(log, model, base, conds, windows, mimics=()):
    """``None``, or where and how ``model`` is worse than on its own replays (the residual tests of
    :meth:`ev3bike.lab.compare.Comparison.calibrate`, at ``UNEXPLAINED_P``), with the kind of effect
    its signature points to. ``mimics``: candidates that take a significant part of the error off but
    are not a finding (an implausible size, or a part only): they too say the model lacks something."""
    from ev3bike.lab.compare import free_mask
    failing, null_preds, _ = worse_than_null(log, model, base)
    if not failing and not mimics:
        return None
    if not null_preds:
        return None
    bands = band_excess(log, base, free_mask(log), null_preds)
    kinds = []
    for cond in sorted((x for x in conds if x["ratio"] is not None), key=lambda x: -x["ratio"]):
        if cond["ratio"] < 1.25:
            break
        for key, kind in KIND_OF_CONDITION.items():
            if cond["condition"].startswith(key):
                kinds.append("%s (the error is %.1fx as large where: %s)" % (kind, cond["ratio"], cond["condition"]))
    channels = sorted(set(ch for ch, _, _ in failing))
    if channels == ["gyro"]:
        kinds.append("an effect seen in the lean only (the gyro's channel departs from the model's own rides, "
                     "the encoder's does not): the gyro itself, or a torque on the bike's lean")
    elif channels == ["steer"]:
        kinds.append("an effect on the steer's drive or mechanics (only the encoder's channel departs)")
    spectral = {}
    for ch in channels:
        b = bands[ch]
        lo, hi = b["band_hz"]
        if b["ratio"] > 1.5:
            spectral.setdefault("slow" if hi <= 2.0 else "fast", []).append(
                "the %s errors carry %.1fx the replays' share of power at %g-%g Hz" % (ch, b["ratio"], lo, hi))
    for speed, notes in sorted(spectral.items()):
        kinds.append("%s dynamics (%s)" % (speed, "; ".join(notes)))
    return dict(failing=failing, channels=channels, bands=bands, windows=windows, kinds=kinds, mimics=list(mimics))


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
        #: where and how the model is worse than its own replays when no candidate explains it
        self.unexplained = None
        #: the best candidate when adding it leaves the model worse than its own replays, and how
        self.partial, self.partial_failing = None, []
        #: candidates this ride cannot tell from the best: held-out errors within SEPARATION_Z standard
        #: errors of its own (paired over 1-s blocks), or parameters in its identifiable group
        self.rivals = []
        if self.best is not None:
            grouped = set(name for name, _, _ in getattr(self.best, "group", ()))
            for f in ranking:
                if f is self.best or not getattr(f, "plausible", True):
                    continue
                # a rival with more parameters (an extra logged signal counts half) loses to the simpler
                # explanation, as in the ranking's penalty
                if f.name in grouped or (f.reduction >= MIN_REDUCTION and f.n_params <= self.best.n_params
                                         and separation(self.best, f) < SEPARATION_Z):
                    self.rivals.append(f)
        #: the suggested ride that would decide it: text, and {amplitude, seconds} (None: no such ride)
        plausible = [f for f in ranking if getattr(f, "plausible", True)]
        # advice: for a best that this ride does not separate from a rival or that takes less than a
        # third of the error off (the bar of a finding a user can rely on), else for the first plausible
        # candidate when nothing is significant
        weak = self.best is not None and (self.rivals or self.best.reduction < 1.0 / 3.0)
        self.advice, self.advice_ride = ride_advice(
            log, self.best if weak else (None if self.best else (plausible[0] if plausible else None)),
            self.rivals)

    @property
    def found(self):
        return self.best is not None

    @property
    def decided(self):
        """A finding this ride separates from every other candidate."""
        return self.best is not None and not self.rivals

    @property
    def verdict(self):
        if self.best is None and self.unexplained:
            u = self.unexplained
            evidence = ["%s %s, p = %.2g" % f for f in u["failing"]]
            evidence += [("%s x%.3g takes %.0f %% off, a size no bike file obtained as this one is (%s) is off by"
                          % (f.name, f.value, 100 * f.reduction, f.parameter.how)) if f.kind != "effect" else
                         ("%s = %.4g %s takes %.0f %% off, but %s" % (f.name, f.value, f.unit, 100 * f.reduction,
                                                                  f.why_not)) for f in u.get("mimics", ())]
            text = ("unexplained: the model is worse than on its own simulated rides (%s) and no candidate of "
                    "the library or the bike file explains it" % "; ".join(evidence))
            if u["windows"]:
                text += "; worst windows %s" % ", ".join("%.0f-%.0f s" % (w["t0_s"], w["t1_s"]) for w in u["windows"])
            if self.partial is not None:
                p = self.partial
                text += ("; the best candidate, %s (held-out error %+.0f %%), leaves it worse than its own rides "
                         "(%s): a part of the error, not its cause"
                         % (p.physics(), -100 * p.reduction,
                            "; ".join("%s %s, p = %.2g" % f for f in self.partial_failing)))
            if u["kinds"]:
                text += ". Its signature points to " + "; or ".join(u["kinds"])
            return text + "." + ("" if not self.advice else " " + self.advice)
        if self.best is None:
            top = self.ranking[0] if self.ranking else None
            extra = ""
            if top is not None:
                extra = (" (best candidate %s: held-out error %+.1f %%, %.1f standard errors from none%s)"
                         % (top.name, -100 * top.reduction, top.z,
                            "; " + top.why_not if (getattr(top, "why_not", None) or "").startswith("not judged")
                            else ""))
            return "no significant missing effect" + extra + ("" if not self.advice else " " + self.advice)
        b = self.best
        text = b.explain("held-out k-step error falls by %.0f %%" % (100 * b.reduction))
        if getattr(b, "still_worse", None):
            text += (" With it the model is still worse than on its own simulated rides (%.0f %% of the departure "
                     "left: %s): add it and diagnose again."
                     % (100 * b.excess_left, "; ".join("%s %s" % (ch, t) for ch, t, _ in b.still_worse)))
        if self.rivals:
            text += (" This ride does not separate it from %s. %s"
                     % (", ".join("%s (%+.0f %%)" % (f.name, -100 * f.reduction) for f in self.rivals),
                        self.advice or "more varied data would separate them."))
        elif self.advice:
            text += " It takes less than a third of the error off. " + self.advice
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
                  "  %-12s %-34s %9s %9s %6s" % ("candidate", "fitted parameter", "fit 1-2", "held-out", "z")]
        for f in self.ranking:
            lines.append("  %-12s %-34s %+8.1f%% %+8.1f%% %6s%s" % (
                f.name if f.kind == "effect" else f.name + " (file)",
                "%s = %.4g +- %s %s" % (f.param, f.value, finite(f.stderr, "%.2g"), f.unit),
                -100 * (1 - f.fit_error), -100 * f.reduction, finite(f.z, "%.1f"),
                " *" if f.significant else (" (%s)" % f.why_not if getattr(f, "why_not", None) else
                                            " (implausible: %s, off by x%.3g-%.3g at most)"
                                            % (f.parameter.how, f.parameter.plausible[0], f.parameter.plausible[1])
                                            if not getattr(f, "plausible", True) else "")))
        lines += ["", "verdict: " + self.verdict]
        return "\n".join(lines)


#: a candidate this many paired standard errors behind the best is told apart from it
SEPARATION_Z = 2.0
#: the z a suggested ride aims at (MIN_Z with a margin for the estimate's own error)
ADVICE_Z = 5.0
#: the held-out reduction a suggested ride aims at: half, a margin over the third a finding needs
#: (the share grows with the amplitude between A and A^2: the controller's reaction grows too)
ADVICE_REDUCTION = 0.5
ADVICE_MAX_S = 600.0


def excitation_amplitude(log):
    """The largest |excitation| on the steer command in the free-riding ticks (duty fraction)."""
    if "exc_ppm" not in log.columns:
        return 0.0
    free = log.free_mask()
    return float(np.max(np.abs(log["exc_ppm"][free]))) * 1e-6 if np.any(free) else 0.0


def ride_advice(log, top, rivals=()):
    """A ride that would decide ``top`` (or separate it from ``rivals``), from this fit's own numbers.

    A parameter's standard error falls as ``1/sqrt(N)`` with the ride's length and as ``1/A`` with
    the excitation's amplitude ``A`` (the information grows with ``N A^2``), so ``z(N, A) = z0
    sqrt(N/N0) A/A0``; the share of the error an effect explains, ``r = q/(1+q)``, grows with its
    signal-to-noise ratio ``q``, which on the simulated rides grows between ``A`` and ``A^2`` (the
    controller's reaction grows too): the advice takes the slower, ``q ~ A``. The ride aims at ``z >= ADVICE_Z`` and ``r >= ADVICE_REDUCTION``
    (or, against rivals, their paired separation at ``SEPARATION_Z + 1``), at most full duty."""
    if top is None:
        return "", None
    free_s = float(np.count_nonzero(log.free_mask())) * log.dt_s
    a0 = excitation_amplitude(log)
    if a0 <= 0:
        return ("This ride has no excitation (exc_ppm is 0): a dither on the steer command decides it; "
                "ride with `excitation: {kind: prbs, amplitude: 0.1, period_ticks: 5}` in the gains file "
                "(docs/lab.md, identification rides).", dict(amplitude=0.1, seconds=max(40.0, free_s)))
    if rivals:
        need_z = SEPARATION_Z + 1.0
        z0 = max(min(separation(top, f) for f in rivals), 0.3)
        amp = 1.0
    else:
        need_z = ADVICE_Z
        z0 = max(top.z if np.isfinite(top.z) else need_z, 0.3)
        r0 = min(max(top.reduction, 0.005), 0.95)
        q0 = r0 / (1.0 - r0)
        q_need = ADVICE_REDUCTION / (1.0 - ADVICE_REDUCTION)
        amp = min(1.0, max(a0, a0 * q_need / q0))
    gain = amp / a0
    seconds = free_s * (need_z / (z0 * gain)) ** 2
    seconds = max(40.0, 10.0 * np.ceil(seconds / 10.0))
    what = "separate %s from %s" % (top.name, ", ".join(f.name for f in rivals)) if rivals else \
        "decide %s" % top.name
    if seconds > ADVICE_MAX_S:
        return ("No ride of up to %.0f s at full-duty dither would %s (z %.1f here at amplitude %.2g over "
                "%.0f s of free riding): smaller than this bike's sensors resolve." % (ADVICE_MAX_S, what, z0,
                                                                                       a0, free_s)), None
    return ("To %s: ride %.0f s with a PRBS dither of amplitude %.2g (this ride: %.2g over %.0f s free): in a "
            "copy of the gains file set `excitation: {kind: prbs, amplitude: %.2g, period_ticks: 5, seed: 1}`, "
            "then `python3 -m ev3bike --once --obstacle-m none --gains GAINS --time-limit %.0f`."
            % (what, seconds, amp, a0, free_s, amp, seconds + 10)), dict(amplitude=float(amp), seconds=float(seconds))


#: candidates (significant ones, best first) whose held-out gain is judged against the model's replays
NULL_CANDIDATES = 3
#: a finding's held-out gain must stand this many of the null's standard deviations above its mean
NULL_Z = 3.0
#: the least null standard deviation assumed (a handful of replays can agree closely by chance)
NULL_SD_MIN = 0.02


def refitted(log, model):
    """``model`` with the parameter of each of its library effects refitted on ``log``, the others held
    (one pass of :func:`refit_jointly`, from the model's values), kept on the log (a replay is refitted
    once for every candidate judged on it).

    What a finding's gain on the log is judged against must come from the same procedure: the model's
    effects were fitted on a ride like this one, and a fit may have a bias (a Coulomb friction came out
    ~15 % low before the lab took its mean over the estimated rate's uncertainty, docs/lab.md, "A friction
    over a tick"). On a replay of the model the refit has that bias too, so whatever a second candidate gains from the
    first one's bias (a steer damping taking the friction left out) it gains on the replays as well,
    and it is a finding only if it gains more on the log (the parametric bootstrap of the whole
    two-stage procedure, Efron & Tibshirani 1993, ch. 6)."""
    names = [e.name for e in model.effects if e.name in EFFECTS]
    if not names:
        return model

    def make():
        fm, tm, _ = split_masks(log)
        if not fm.any() or not tm.any():
            return model
        base = predict(log, model, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
        sf, st = ErrorScale(base, fm, FIT_HORIZONS), ErrorScale(base, tm, SCORE_HORIZONS)
        # one pass: a replay starts its effects at their true values (the model's), so a pass moves each by
        # its own sampling error and the next ones only by what the others moved (on the steer play + gyro
        # drift ride, passes to convergence over six replays made the last diagnosis ~4x as long)
        return refit_jointly(log, model, names, fm, tm, sf, st, name=model.name, max_passes=1, scored=False)[0]
    return log.derived(("refitted", model.name, repr(model.effects), params_key(model.params)), make)


#: a joint refit stops when no effect's parameter moved by more than this share of its standard error
#: in a pass (or by more than a few of the scalar search's own tolerance)
REFIT_SHARE_OF_STDERR = 0.1
REFIT_MAX_PASSES = 8


def refit_jointly(log, model, names, fit_mask, test_mask, scale_fit, scale_test, name=None,
                  max_passes=REFIT_MAX_PASSES, scored=True):
    """``(model, fits)``: the effects ``names`` of ``model`` refitted on ``log`` by coordinate descent, each
    with the others held, pass after pass until none moves by more than ``REFIT_SHARE_OF_STDERR`` of its
    standard error (at most ``max_passes``); ``fits``: each effect's last :class:`EffectFit`.

    One pass stops wherever the order of discovery left it: two effects hidden together (a dead zone of
    0.08 and a gyro drift of 0.05 deg/s per s) were fitted as 0.073 and 0.040 after the drift was added to
    the dead zone (the drift fitted with the dead zone's first, biased 0.042 held), and the model then
    failed its own rides' residual tests ("unexplained"); to convergence they are 0.082 +- 0.001 and
    0.051 +- 0.001, whatever the order (the 1-2-step cost is one smooth function of both).

    ``scored=False``: the fits' values only (:func:`fit_effect`), for one pass (whether a pass moved an
    effect is judged on its standard error)."""
    if not scored and max_passes > 1:
        raise ValueError("an unscored refit is one pass: the passes stop on the fits' standard errors")
    new = model
    fits = {}
    for _ in range(max_passes):
        moved = False
        for n in names:
            old = [e for e in new.effects if e.name == n][0]
            cls = type(old)
            spec = cls.parameters[0]
            lo, hi = cls.search[spec.name]
            rest = new.without_effect(n)
            g = fit_effect(log, rest, n, fit_mask, test_mask, scale_fit, scale_test, scored=scored)
            fits[n] = g
            step = abs(g.value - old.values[spec.name])
            if step > max(REFIT_SHARE_OF_STDERR * g.stderr, 4 * (hi - lo) * FIT_XATOL):
                moved = True
            new = rest.with_effect(g.effect, name=name, keep_order_of=new)
        if not moved or len(names) < 2:
            break
    return new, fits


def bias_corrected(log, model):
    """``model`` with each library effect's parameter corrected for its fit's bias by the bootstrap
    (Efron & Tibshirani 1993, ch. 10.2): ``v_bc = 2 v - mean(v*)``, ``v*`` the same effect refitted
    (:func:`refitted`) on each of the model's replays, where its true value is ``v``; kept within the
    effect's range. The model itself when it has no library effect or no replays.

    A finding's fit may have a bias (a Coulomb friction of 0.006 N m fitted as 0.0051 on a 0.1-duty ride
    before the lab's friction over a tick, docs/lab.md; on replays of 0.0051 as 0.0043): the model on the
    log then lacks the part left out
    (0.0009 N m), its replays lack only their own refit's (0.0008 of 0.0051), and a second candidate
    that takes up the part left out (a gain 0.89, a dead zone of 0.018: -38 % on the log) gains less
    on them (-21 %). Replays of the corrected model (0.0059) leave out what the log leaves out."""
    from ev3bike.lab.replay import replays
    names = [e.name for e in model.effects if e.name in EFFECTS]
    if not names:
        return model
    runs = replays(log, model)
    if len(runs) < 2:
        return model
    refits = [refitted(r, model) for r in runs]
    new = model
    for name in names:
        e = [x for x in model.effects if x.name == name][0]
        spec = type(e).parameters[0]
        v = e.values[spec.name]
        star = [[x for x in m.effects if x.name == name][0].values[spec.name] for m in refits]
        corrected = float(np.clip(2.0 * v - float(np.mean(star)), spec.lower, spec.upper))
        new = new.without_effect(name).with_effect(type(e)(**{spec.name: corrected}), name=model.name,
                                                   keep_order_of=new)
    return new


def null_reductions(model, f, runs):
    """The held-out reductions candidate ``f`` gets on rides simulated with ``model`` (no such effect),
    each against the model's own effects refitted on that ride (:func:`refitted`)."""
    from ev3bike.lab.paramfit import fit_parameter
    out = []
    for r in runs:
        fm, tm, _ = split_masks(r)
        if not fm.any() or not tm.any():
            continue
        model_r = refitted(r, model)
        base = predict(r, model_r, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
        sf, st = ErrorScale(base, fm, FIT_HORIZONS), ErrorScale(base, tm, SCORE_HORIZONS)
        if f.kind == "effect":
            g = fit_effect(r, model_r, f.name, fm, tm, sf, st)
        else:
            g = fit_parameter(r, model_r, f.name, sf, st, FIT_HORIZONS, SCORE_HORIZONS, plant_starts=PLANT_STARTS)
        out.append(g.reduction)
    return out


#: a candidate's gain within this many of its bar's standard errors of the bar is judged again on more
#: replays (:func:`beats_null`), up to ``NULL_MAX_REPLAYS`` of them
NULL_MARGIN_SE = 2.0
NULL_MAX_REPLAYS = 24


def null_bar(log, null, runs):
    """``(bar, se)``: the gain a finding must beat, the mean of the gains ``null`` on the replays ``runs``
    plus ``NULL_Z`` of their standard deviations (scaled from the replays' held-out ticks to the log's,
    ``1/sqrt(N)``), and the bar's own standard error from ``m`` replays: its mean's ``s / sqrt(m)`` and
    its standard deviation's ``s / sqrt(2 (m - 1))`` (a normal sample's), ``s sqrt(1/m + Z^2 k^2 / (2 (m-1)))``."""
    _, test_mask, _ = split_masks(log)
    n_log = float(np.count_nonzero(test_mask))
    n_rep = float(np.mean([np.count_nonzero(split_masks(r)[1]) for r in runs]))
    m = len(null)
    k = np.sqrt(n_rep / max(n_log, 1.0))
    s = max(float(np.std(null, ddof=1)), NULL_SD_MIN)
    bar = float(np.mean(null)) + NULL_Z * s * k
    return bar, s * float(np.sqrt(1.0 / m + (NULL_Z * k) ** 2 / (2.0 * (m - 1))))


def beats_null(log, model, f, runs, more=None):
    """Whether candidate ``f``'s held-out gain on ``log`` beats what it gains on ``runs``, the replays of
    ``model`` (:mod:`ev3bike.lab.replay`), where it is not there: what closed-loop bias, quantisation,
    the bias of the model's own fitted effects (:func:`refitted`) and chance give any candidate on a
    ride like this one (:func:`null_bar`). Sets ``f.null_reductions`` and ``f.null_bar``.

    Six replays know the bar only roughly: on the Coulomb ride of tests/lab/test_null.py (the friction
    added as it was fitted then, 18 % low, a gain of 0.906 taking 29.3 % off) six draws of the same six replays put the gain's bar at
    0.28, 0.31, 0.33, 0.35, 0.37 and 0.43 (30 replays: a mean of 0.195, a standard deviation of 0.075,
    a bar of 0.357), so a gain that near it was a finding or not as the draw fell (a change of 1e-15
    in the torque noise's scale redraws every replay). So a gain within ``NULL_MARGIN_SE`` of the
    bar's standard errors of it is judged again on more replays of the same null, ``more(k)`` (the
    next rides from the ``k``-th, or an empty list), until it is clear of the bar or
    ``NULL_MAX_REPLAYS`` have ridden (a sequential Monte Carlo test: Besag & Clifford 1991,
    Biometrika 78(2)).

    Fails closed: with fewer than two usable replays (the others fell, or had no blocks to fit and
    score) there is no null to beat, and a candidate judged on nothing is not a finding
    (``f.null_bar`` is then infinite and ``f.why_not`` says why)."""
    null = null_reductions(model, f, runs)
    used = list(runs)
    while len(null) >= 2 and more is not None and len(used) < NULL_MAX_REPLAYS:
        bar, se = null_bar(log, null, used)
        if abs(f.reduction - bar) >= NULL_MARGIN_SE * se:
            break
        extra = more(len(used))
        if not extra:
            break
        null = null + null_reductions(model, f, extra)
        used += extra
    f.null_reductions = null
    if len(null) < 2:
        f.null_bar = float("inf")
        f.why_not = ("not judged: %d of the model's own %d simulated rides could be scored (the rest fell or "
                     "were too short), and a gain with no null to beat is no finding" % (len(null), len(runs)))
        return False
    f.null_bar = null_bar(log, null, used)[0]
    return f.reduction > f.null_bar


#: the drive's speedometer (encoder counts times the bike file's wheel radius) against the ground
#: speed: a rubber tyre rolls on a radius under its unloaded one (its deflection under the bike's
#: weight, 1-2 mm of a LEGO tyre's 41 mm) and slips a little under drive: a few per cent
SPEEDOMETER_ERROR = 0.05


def check_against_log(log, f):
    """Mark an effect whose fitted value contradicts what the log measures as not plausible: a speed
    effect's speed outside the free-riding speeds the drive logged (5-95 %) by more than the
    speedometer's own error (``SPEEDOMETER_ERROR``) and ``MIN_Z`` of the fit's standard errors (what
    the ride cannot tell from the logged speed). It then acts like something else (a lean friction
    fits as a slower bike: 0.40 m/s against 0.52 logged)."""
    from ev3bike.physics.effectbase import SpeedEffect
    if f.kind != "effect" or not isinstance(f.effect, SpeedEffect):
        return
    free = log.free_mask()
    if not np.any(free):
        return
    lo, hi = np.percentile(log.speed_mps[free], [5, 95])
    slack = MIN_Z * f.stderr if np.isfinite(f.stderr) else float("inf")
    if not ((1 - SPEEDOMETER_ERROR) * lo - slack <= f.value <= (1 + SPEEDOMETER_ERROR) * hi + slack):
        f.plausible = False
        f.significant = False
        f.why_not = ("the drive logged %.3g-%.3g m/s (5-95 %% of the free riding), and %.3g +- %.2g m/s is "
                     "beyond its speedometer's %.0f %% and %g standard errors: a speed this far from it acts like "
                     "another effect" % (lo, hi, f.value, f.stderr, 100 * SPEEDOMETER_ERROR, MIN_Z))


def more_replays(log, model, runs):
    """``more(k)``: the replays of ``model`` after the first ``k`` (``k >= len(runs)``), in sets of as many
    as ``runs``, with their noises (:func:`ev3bike.lab.replay.replays` matched them to the log once), each
    set ridden once for every candidate that needs it; an empty list when ``runs`` is."""
    from ev3bike.lab.replay import simulate
    extra = []
    sets = [0]

    def more(k):
        while runs and len(runs) + len(extra) <= k and sets[0] * len(runs) < NULL_MAX_REPLAYS:
            # the next set's seed: far from the replays' own (0) and their pilot's (1)
            sets[0] += 1
            extra.extend(simulate(log, model, len(runs), seed=100 + sets[0], torque_scale=runs[0].torque_scale,
                                  gyro_hold=runs[0].gyro_hold))
        return extra[k - len(runs):k]
    return more


def own_channel(effect):
    """The sensor channel an effect's signature is in: ``steer`` for the steer's drive and mechanics (the
    duty, a torque on the shaft, the play), ``gyro`` for the gyro's reading, None for one that changes
    the whole dynamics (the speed)."""
    from ev3bike.physics.effectbase import DutyEffect, GyroEffect, PlayEffect, TorqueEffect
    if isinstance(effect, (DutyEffect, TorqueEffect, PlayEffect)):
        return "steer"
    if isinstance(effect, GyroEffect):
        return "gyro"
    return None


def decide(log, model, ranking, base, n_candidates=NULL_CANDIDATES):
    """The finding, judged against the model's own rides: ``partial`` (a parameter that takes a part
    of the error off, and the residual tests it still fails) or None; the finding goes first in
    ``ranking``, every other candidate is left not significant.

    The significant candidates are tried best first, at most ``n_candidates`` of them. Each must beat
    its gain on the model's replays (:func:`beats_null`; a model with fitted effects rides them with
    each effect's fit bias corrected, :func:`bias_corrected`). An effect that does is the finding: it acts
    at one place of the signal path with its own signature and stands on its held-out gain (two
    effects hidden together are found one after the other). A parameter of the bike file changes the
    dynamics everywhere, so it can take a part of the error of physics the model lacks (a steer spring:
    the trail, the mass): it is the finding only if the model with it is no worse than on its own
    rides, or has lost most of the excess of the residual tests over them (a fit is never exact, and a
    long ride resolves small departures); else it is reported as a part of the error, and the next
    candidate is judged the same way (from its null on: a candidate is never named untested)."""
    from ev3bike.lab.replay import replays
    runs = None
    partial = None
    base_parts = None
    tried = 0
    for f in [f for f in ranking if f.significant]:
        f.significant = False
        if tried >= n_candidates:
            continue
        tried += 1
        if runs is None:
            # a model with fitted effects: its replays with each effect's fit bias corrected, so that
            # a refit on them leaves out what the fit on the log left out (bias_corrected)
            null_model = bias_corrected(log, model)
            runs = replays(log, null_model)
            more = more_replays(log, null_model, runs)
        if not beats_null(log, null_model, f, runs, more):
            continue
        own = own_channel(f.effect) if f.kind == "effect" else None
        if own is not None:
            # An effect at one place of the signal path leaves its signature in that place's channel: the
            # right one makes that channel's residual tests no worse (the first of two hidden effects too,
            # whose other channel may stay as bad). One that takes error off the other channel only, and
            # leaves its own worse than without it, mimics physics elsewhere (a steer friction fitted to a
            # lean friction: its steer tests got worse, the gyro's better).
            if base_parts is None:
                _, _, base_parts = worse_than_null(log, model, base)
            rest, _, parts = worse_than_null(log, f.model)
            before, after = excess_on_one_yardstick(base_parts, parts)
            if rest and after.get(own, 0.0) > before.get(own, 0.0):
                f.why_not = ("it acts on the %s and leaves the %s's residual tests worse than without it (excess "
                             "over the model's own rides %.0f, before %.0f)"
                             % ("steer's drive or mechanics" if own == "steer" else "gyro's reading",
                                own, after.get(own, 0.0), before.get(own, 0.0)))
                continue
        if f.kind != "effect":
            if base_parts is None:
                _, _, base_parts = worse_than_null(log, model, base)
            rest, _, parts = worse_than_null(log, f.model)
            before, after = (sum(x.values()) for x in excess_on_one_yardstick(base_parts, parts))
            f.excess_left = after / before if before > 0 else 0.0
            f.still_worse = rest
            if rest and after > EXPLAIN_SHARE * before:
                if partial is None:
                    partial = (f, rest)
                continue
        f.significant = True
        ranking.remove(f)
        ranking.insert(0, f)
        break
    return partial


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


def diagnose(log, model, effects=None, progress=None, parameters=None, calibrate=True):
    """Locate the errors of ``model`` on ``log`` and rank the missing effects and the wrong parameters
    of its bike file (module docstring). ``effects``, ``parameters``: the candidates (default: all).
    ``calibrate``: a finding must also beat what it gains on rides simulated with ``model``."""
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
    for f in ranking:
        check_against_log(log, f)
    if parameters is None:
        # candidates named by effect only: those; else every parameter of the bike file too
        parameters = () if effects is not None else parameter_names()
    pfits = []
    for n in parameters:
        if progress:
            progress(n)
        pfits.append(fit_parameter(log, model, n, scale_fit, scale_test, FIT_HORIZONS, SCORE_HORIZONS,
                                   plant_starts=PLANT_STARTS))
    ranking += groups(pfits)
    ranking.sort(key=lambda f: -f.score)
    partial = decide(log, model, ranking, base) if calibrate else None
    conds, err = conditions(log, base, scored)
    windows = _windows(log.t_s, err, scored)
    d = Diagnosis(model, log, ranking, windows, conds, base)
    if calibrate and d.best is None and partial is not None:
        d.partial, d.partial_failing = partial
    if calibrate and d.best is None:
        mimics = [f for f in ranking if f.reduction >= MIN_REDUCTION and f.z > MIN_Z
                  and (not getattr(f, "plausible", True) or getattr(f, "why_not", None))
                  and not (getattr(f, "why_not", None) or "").startswith("not judged")]
        d.unexplained = unexplained(log, model, base, conds, windows, mimics)
    return d
