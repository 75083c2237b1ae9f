"""Add a fitted effect to a model, or correct a parameter of its bike file:
``ev3bike lab add LOG --effect NAME --out NEW_MODEL`` (``--param NAME`` for a parameter, which also
writes the corrected bike file beside the model).

The effect's parameter is fitted exactly as :mod:`ev3bike.lab.diagnose` fits a
candidate (on the even 5-s blocks, scored on the odd ones), and the model file
is written with one more entry in ``effects`` and the fit's standard error and
held-out error reduction under ``fit``. The effects already in the model are
refitted with the new one, all together to convergence (their first fit saw the
new effect's error as theirs, and the new one's saw their biased values).
"""
import os


from ev3bike.errors import UserError
from ev3bike.lab.diagnose import (FIT_HORIZONS, PLANT_STARTS, SCORE_HORIZONS, error_scales, fit_effect,
                                  refit_jointly, split_masks)
from ev3bike.lab.paramfit import ParamFit, corrected_model, fit_parameter
from ev3bike.physics.corrections import PARAMETERS, write_bike_file
from ev3bike.physics.model import save_model
from ev3bike.lab.predict import predict
from ev3bike.physics.effects import EFFECTS


def fit_and_add(log, model, name):
    """``(new_model, fit)``: ``model`` with effect ``name`` fitted on ``log`` added, or with the bike
    file's parameter ``name`` (:data:`ev3bike.physics.corrections.PARAMETERS`) corrected."""
    if name not in EFFECTS and name not in PARAMETERS:
        raise UserError("%s: neither an effect (known: %s) nor a parameter of the bike file (known: %s)"
                        % (name, ", ".join(EFFECTS), ", ".join(PARAMETERS)))
    fit_mask, test_mask, _ = split_masks(log)
    if not fit_mask.any() or not test_mask.any():
        raise UserError("%s: too little free riding to fit an effect" % log.source)
    base = predict(log, model, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
    scale_fit, scale_test = error_scales(log, base, fit_mask, test_mask)
    if name in PARAMETERS:
        par = PARAMETERS[name]
        if par.equivalent_effect:
            # the same physics as an effect of the library: fitted as that effect, written as the parameter
            g = fit_effect(log, model, par.equivalent_effect, fit_mask, test_mask, scale_fit, scale_test)
            f = ParamFit(par, corrected_model(model, name, g.value), g.value, g.stderr, g.fit_error,
                         g.test_error, 1)
            f.test_blocks = g.test_blocks
        else:
            f = fit_parameter(log, model, name, scale_fit, scale_test, FIT_HORIZONS, SCORE_HORIZONS,
                              plant_starts=PLANT_STARTS)
        new = f.model
    else:
        f = fit_effect(log, model, name, fit_mask, test_mask, scale_fit, scale_test)
        new = model.with_effect(f.effect)
    if model.effects:
        # The effects already in the model were fitted without this one: refit them and the new one
        # together (coordinate descent to convergence, diagnose.refit_jointly), then score the whole on
        # the held-out part.
        names = [e.name for e in model.effects if e.name in EFFECTS]
        if name in EFFECTS and name not in names:
            names.append(name)
        new, fits = refit_jointly(log, new, names, fit_mask, test_mask, scale_fit, scale_test)
        if name in fits:
            f = fits[name]
            f.model = new
        test_error = scale_test.relative(predict(log, new, SCORE_HORIZONS, plant_starts=PLANT_STARTS))
        f.reduction = 1.0 - test_error
        f.test_error = test_error
    return new, f


def bike_file_path(model_path):
    """Where ``lab add`` writes the corrected bike file of a model written to ``model_path``."""
    stem, ext = os.path.splitext(model_path)
    return stem + "-bike" + (ext or ".yaml")


def write_model(model, path, fits=(), log_source=None):
    """Write ``model`` (YAML, format ``ev3bike-model/1``) with the fits' uncertainties under ``fit``.

    A model whose bike file the lab corrected (``model.corrections``) also gets that bike file,
    written beside it (:func:`bike_file_path`), which the model names as its ``params`` and
    ``ev3bike design`` reads; returns the model's path."""
    fit = {}
    for f in fits:
        entry = {"param": f.param, "value": float("%.4g" % f.value), "stderr": float("%.3g" % f.stderr),
                 "heldout_reduction": float("%.3f" % f.reduction), "log": os.path.basename(log_source or "")}
        if getattr(f, "kind", "effect") == "parameter":
            entry["meaning"] = f.physics()
        fit[f.name] = entry
    if model.corrections:
        bike = bike_file_path(path)
        note = "%s with %s (ev3bike lab add, from %s)" % (
            model.params_ref, ", ".join("%s x%.4g" % kv for kv in sorted(model.corrections.items())),
            os.path.basename(log_source or "a log"))
        write_bike_file(model.params, bike, note)
        fit["corrections"] = {"of": model.params_ref, "factors": {k: float("%.4g" % v) for k, v in model.corrections.items()}}
        model = model.with_params(model.params, model.corrections, params_ref=os.path.basename(bike))
    return save_model(model, path, fit)


class EffectEstimator(object):
    """scikit-learn-like face of ``lab add``: ``fit(log, model)``, ``predict(log)``, ``score(log)``.

    >>> est = EffectEstimator("deadzone").fit(log, load_model("lego"))
    >>> est.value_, est.stderr_, est.model_          # fitted parameter, its standard error, the new model
    >>> est.score(other_log)                          # mean 10-step fit % (steer, gyro) on another ride
    """

    def __init__(self, name):
        self.name = name

    def fit(self, log, model):
        """Fit the effect on ``log`` added to ``model`` (as ``lab add``); returns self."""
        self.model_, self.fit_ = fit_and_add(log, model, self.name)
        self.value_ = self.fit_.value
        self.stderr_ = self.fit_.stderr
        return self

    def predict(self, log, horizons=SCORE_HORIZONS):
        """k-step-ahead predictions (:class:`ev3bike.lab.predict.Prediction`) of the fitted model."""
        return predict(log, self.model_, horizons)

    def score(self, log, k=10):
        """Mean over the two channels of the k-step fit % on ``log``."""
        from ev3bike.lab.compare import compare
        return float(sum(compare(log, self.model_, horizons=(1, k)).fit[k]) / 2.0)
