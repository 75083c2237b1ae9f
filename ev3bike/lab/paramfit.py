"""A wrong parameter of the bike file as a candidate: fitted and scored as an effect is.

Each parameter of :data:`ev3bike.physics.corrections.PARAMETERS` is multiplied by
a factor ``s`` (1 = the bike file) and fitted like an effect's parameter
(:mod:`ev3bike.lab.diagnose`): on the 1-2-step prediction errors of the fit
blocks, scored by the k-step error on the held-out blocks, one parameter's
penalty. The fit is a Gauss-Newton search on ``x = ln s`` (the errors are a
smooth function of a physical constant, unlike a dead zone's width, so a few
steps from ``s = 1`` converge; a step that does not lower the cost is halved):

    x <- x - (d . r) / (d . d),     d = (r(x + h) - r(x)) / h

with ``r`` the normalised residual vector of :class:`ev3bike.lab.diagnose.ErrorScale`.
Its standard error is the same block-summed sandwich as an effect's
(``(sum_blocks (d . r)^2)^(1/2) / (d . d)``, Gauss-Newton), here in ``ln s``.

**Groups.** One ride may not tell two parameters apart: when their derivatives
``d`` at the bike file are nearly parallel (``|cos| >= GROUP_COS``) a change of
one moves every prediction as a change of the other does, and only a
combination ``s_i s_j^c`` (``c = cos |d_j| / |d_i|``) is identified: the verdict
says so (``"k/beta is identified, k and beta separately are not"``).
"""
import numpy as np

from ev3bike.lab.predict import predict
from ev3bike.physics.corrections import PARAMETERS, corrected_params

#: derivatives this parallel (cosine) make two parameters one group on a ride
GROUP_COS = 0.95
#: step of the numerical derivative in ln s
STEP_LN = 0.02
MAX_ITER = 6


def corrected_model(model, name, scale):
    """``model`` with the bike file's parameter ``name`` multiplied by ``scale``."""
    corrections = dict(model.corrections)
    corrections[name] = corrections.get(name, 1.0) * float(scale)
    params = corrected_params(model.params, {name: float(scale)})
    return model.with_params(params, corrections)


class ParamFit(object):
    """One parameter candidate: its factor, uncertainty, held-out score (the face of an ``EffectFit``)."""

    kind = "parameter"

    def __init__(self, parameter, model, scale, stderr, fit_error, test_error, n_params, d0=None, idx0=None,
                 significance=None):
        from ev3bike.lab.diagnose import MIN_REDUCTION, MIN_Z, PENALTY_PER_PARAM
        self.parameter = parameter
        self.name = parameter.name
        self.param = "scale"
        self.model = model
        self.value = float(scale)
        self.stderr = float(stderr)
        self.fit_error = float(fit_error)
        self.test_error = float(test_error)
        self.n_params = n_params
        self.reduction = 1.0 - self.test_error
        self.score = self.reduction - PENALTY_PER_PARAM * n_params
        self.null = 1.0
        self.z = abs(self.value - 1.0) / self.stderr if self.stderr > 0 else float("inf")
        lo, hi = parameter.plausible
        #: within the factors a bike file obtained as this one is can be off by
        self.plausible = lo <= self.value <= hi
        self.significant = self.reduction >= MIN_REDUCTION and self.z > MIN_Z and self.plausible
        self.d0, self.idx0 = d0, idx0
        self.group = []          # [(other name, cosine, exponent)] filled by :func:`groups`
        self.unit = "x the file's"
        self.title = parameter.title

    @property
    def file_value(self):
        return self.parameter.file_value(self.model.params.raw) / self.value if self.value else float("nan")

    def describe(self):
        return "%s = %.3g +- %.2g of the file's value" % (self.name, self.value, self.stderr)

    def physics(self):
        """The verdict in physics: what is wrong, by how much, what it means."""
        v0 = self.parameter.file_value(self.model.params.raw) / self.value
        text = ("%s is %.2f +- %.2f of the file's value (%.4g -> %.4g %s): %s"
                % (self.title, self.value, self.stderr, v0, v0 * self.value, self.parameter.unit,
                   self.parameter.meaning(self.value)))
        if self.group:
            parts = []
            for other, cos, c in self.group:
                combo = "%s%s%s" % (self.name, "/" if c < 0 else "*", other) if abs(abs(c) - 1) < 0.25 else \
                    "%s*%s^%.2f" % (self.name, other, c)
                parts.append("%s is identified, %s and %s separately are not (their effects on this ride "
                             "correlate %.2f)" % (combo, self.name, other, abs(cos)))
            text += "; " + "; ".join(parts)
        return text

    def explain(self, held_out_note):
        return "wrong parameter: %s; %s." % (self.physics(), held_out_note)

    def __repr__(self):
        return "ParamFit(%s, held-out reduction %.1f %%)" % (self.describe(), 100 * self.reduction)


def _residuals(log, model, scale_fit, horizons, plant_starts):
    return scale_fit.residuals(predict(log, model, horizons, plant_starts=plant_starts))


def fit_parameter(log, model, name, scale_fit, scale_test, fit_horizons, score_horizons, plant_starts=None):
    """Fit the factor of the bike file's parameter ``name`` (module docstring); a :class:`ParamFit`."""
    from ev3bike.lab.diagnose import sandwich_stderr
    par = PARAMETERS[name]
    lo, hi = np.log(par.search[0]), np.log(par.search[1])

    def res(x):
        m = corrected_model(model, name, np.exp(x))
        return _residuals(log, m, scale_fit, fit_horizons, plant_starts)

    x = 0.0
    idx, r = res(x)
    c = float(np.mean(r ** 2))
    d0 = None
    d = None
    for it in range(MAX_ITER):
        h = STEP_LN if x + STEP_LN <= hi else -STEP_LN
        ih, rh = res(x + h)
        if len(ih) != len(idx):
            break
        d = (rh - r) / h
        if d0 is None:
            d0 = d
        dd = float(np.sum(d * d))
        if dd <= 0:
            break
        step = float(np.clip(-np.sum(d * r) / dd, -0.7, 0.7))
        step = float(np.clip(x + step, lo, hi)) - x
        improved = False
        for _ in range(4):
            it_, rt = res(x + step)
            ct = float(np.mean(rt ** 2))
            if len(it_) == len(idx) and ct < c:
                improved = True
                break
            step *= 0.5
        if not improved:
            break
        x, r, c = x + step, rt, ct
        d = None
        if abs(step) < 0.003:
            break
    if d is None:
        h = STEP_LN if x + STEP_LN <= hi else -STEP_LN
        ih, rh = res(x + h)
        d = (rh - r) / h if len(ih) == len(idx) else np.zeros_like(r)
    se_ln = sandwich_stderr(idx, r, d)
    scale = float(np.exp(x))
    best = corrected_model(model, name, scale)
    pred = predict(log, best, score_horizons, plant_starts=plant_starts)
    f = ParamFit(par, best, scale, scale * se_ln, c, scale_test.relative(pred), 1, d0=d0, idx0=idx)
    f.test_blocks = scale_test.blocks(pred)
    return f


def groups(fits, threshold=GROUP_COS):
    """Fill each fit's ``group``: the parameters whose derivative at the file is nearly parallel to its own."""
    usable = [f for f in fits if f.d0 is not None and np.any(f.d0)]
    for f in usable:
        f.group = []
        for g in usable:
            if g is f or len(g.idx0) != len(f.idx0):
                continue
            a, b = f.d0.ravel(), g.d0.ravel()
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            cos = float(np.dot(a, b) / (na * nb))
            if abs(cos) >= threshold:
                f.group.append((g.name, cos, float(np.sign(cos) * nb / na)))
    return fits


def parameter_names(effects_available=None):
    """The parameters fitted as themselves: those with an equivalent effect are fitted as that effect."""
    return [n for n, p in PARAMETERS.items() if p.equivalent_effect is None]
