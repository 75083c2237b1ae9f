"""The lab's k-step-ahead prediction of a log, as an overlay for the replay.

:func:`ev3bike.lab.predict.predict` runs a lab model ``k`` ticks ahead from
the Kalman-estimated state at every free tick (phase ``run``, kickstand up) and
returns what the sensors would read, the steer encoder and the gyro, and the
model's own lean angle (no sensor reads the lean). The replay shows the
predicted steer ``yhat(t | t - k)`` and lean ``theta(t | t - k)`` on the orange
bike, against the run's steer and the brick's estimate of its lean.
"""
import numpy as np

from ev3bike.errors import ConfigError, UserError
from .page import PredictionOverlay


def lab_prediction(log, model_ref, horizon):
    """A :class:`~ev3bike.view.page.PredictionOverlay` of the lab's ``horizon``-step steer and lean on ``log``.

    ``log``: the lab's RideLog; ``model_ref``: a lab model file, or a parameters
    name or file (its nominal model), as ``ev3bike.physics.model.load_model`` takes.
    Only the ticks the lab predicts (free segments longer than ``horizon``) are kept.
    """
    from ev3bike.physics.model import load_model
    from ev3bike.lab.predict import predict
    if int(horizon) != horizon or horizon < 1:
        raise ConfigError("--horizon", "must be a whole number of ticks >= 1, got %r" % (horizon,))
    horizon = int(horizon)
    model = load_model(model_ref)
    pred = predict(log, model, horizons=(horizon,))
    steer = pred.yhat[horizon][:, 0]
    lean = pred.lean[horizon]
    known = np.isfinite(steer) & np.isfinite(lean)
    if np.count_nonzero(known) < 2:
        raise UserError("%s: the lab predicts nothing %d ticks ahead here (it needs a free stretch, "
                        "phase=run with the kickstand up, longer than that)" % (log.source, horizon))
    name = model.name if model.name != "nominal" else "nominal " + model.params.name
    label = "%s, %d-step-ahead steer and lean (%.2f s)" % (name, horizon, horizon * log.dt_s)
    return PredictionOverlay(log.t_s[known], lean[known], steer[known], label=label)
