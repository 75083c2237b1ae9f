"""The lab's model file: a bike parameters file plus a list of physical effects.

Format ``ev3bike-model/1`` (YAML)::

    format: ev3bike-model/1
    name: nominal+deadzone
    params: lego              # a built-in parameters name, or a path (relative to this file)
    speed_mps: 0.531          # the speed the lateral dynamics are frozen at (default: the design speed)
    effects:                  # "add the effect" = one more entry
      - {name: deadzone, width: 0.081}
    fit: {deadzone: {param: width, stderr: 0.004, heldout_reduction: 0.84}}

``fit`` (written by ``ev3bike lab add``: each effect's standard error and held-out
error reduction) is for the reader and ignored on loading.
"""
import os

import yaml

from ev3bike.errors import ConfigError, UserError
from ev3bike.onboard.schema import a_mapping, file_format, no_unknown, number, string   # one wording of each fault
from ev3bike.physics.effects import make_effect
from ev3bike.physics.params import load_params

FORMAT = "ev3bike-model/1"
#: The keys of a model file (anything else is a typo, e.g. ``effect:`` for ``effects:``).
MODEL_KEYS = ("format", "name", "params", "speed_mps", "effects", "fit")
#: The largest frozen speed accepted (m/s): the lateral model of a bike, not of a car.
MAX_SPEED_MPS = 50.0
#: The first line of a model file ``lab add`` writes.
MODEL_HEADER = "# ev3bike lab model: bike parameters + physical effects (docs/lab.md)\n"


class LabModel(object):
    """A candidate model: bike parameters, frozen speed, effects (in the order they act)."""

    def __init__(self, params, speed_mps=None, effects=(), name=None, params_ref=None, corrections=None):
        self.params = params
        self.speed_mps = float(params.design.design_speed if speed_mps is None else speed_mps)
        self.effects = list(effects)
        self.params_ref = params_ref if params_ref is not None else params.name
        #: {bike-file parameter: factor} the lab applied to ``params_ref``'s values (already in ``params``)
        self.corrections = dict(corrections or {})
        self.name = name or self.default_name()

    def default_name(self):
        """``nominal+beta*2.46+deadzone+...``: the bike file's corrections, then the effects in the order they act."""
        return "+".join(["nominal"] + ["%s*%.3g" % kv for kv in sorted(self.corrections.items())]
                        + [e.name for e in self.effects])

    def with_params(self, params, corrections, params_ref=None):
        """A new model with the corrected bike ``params`` (``corrections``: the factors applied so far)."""
        return LabModel(params, self.speed_mps, self.effects, params_ref=params_ref or self.params_ref,
                        corrections=corrections)

    def with_effect(self, effect, name=None, keep_order_of=None):
        """A new model with ``effect`` added (replacing an effect of the same kind).

        ``keep_order_of``: a model whose effect order to keep (the effect goes back to its place).
        """
        effects = [e for e in self.effects if e.name != effect.name] + [effect]
        if keep_order_of is not None:
            order = keep_order_of.effect_names()
            effects.sort(key=lambda e: order.index(e.name) if e.name in order else len(order))
        m = LabModel(self.params, self.speed_mps, effects, params_ref=self.params_ref, corrections=self.corrections)
        m.name = name or m.default_name()
        return m

    def without_effect(self, name):
        """A new model without the effect called ``name``."""
        m = LabModel(self.params, self.speed_mps, [e for e in self.effects if e.name != name],
                     params_ref=self.params_ref, corrections=self.corrections)
        return m

    def effect_names(self):
        """The names of the model's effects, in the order they act."""
        return [e.name for e in self.effects]

    def to_dict(self):
        """The model as the ``ev3bike-model/1`` document :func:`save_model` writes."""
        out = {"format": FORMAT, "name": self.name, "params": self.params_ref,
               "speed_mps": round(self.speed_mps, 6), "effects": []}
        for e in self.effects:
            entry = {"name": e.name}
            entry.update({k: float("%.6g" % v) for k, v in e.values.items()})
            out["effects"].append(entry)
        return out

    def __repr__(self):
        return "LabModel(%r, speed_mps=%g, effects=%r)" % (self.name, self.speed_mps, self.effects)


def nominal_model(params="lego", speed_mps=None):
    """The bike file alone, frozen at its design speed (or ``speed_mps``)."""
    p = load_params(params) if isinstance(params, str) else params
    return LabModel(p, speed_mps, (), params_ref=params if isinstance(params, str) else p.name)


def load_model(path_or_name=None):
    """A model file; ``None``, a parameters name (``lego``) or a parameters file gives the nominal model."""
    if path_or_name is None:
        return nominal_model("lego")
    if not os.path.exists(path_or_name) or not path_or_name.endswith((".yaml", ".yml")):
        if os.path.sep not in path_or_name and not path_or_name.endswith((".yaml", ".yml")):
            return nominal_model(path_or_name)
        raise UserError("%s: no such model file" % path_or_name)
    from ev3bike.onboard.safe_yaml import load_yaml, read_bytes
    data = load_yaml(read_bytes(path_or_name, path_or_name, "model file"), path_or_name, "model file")
    a_mapping(data, "", path_or_name)
    if str(data.get("format", "")).startswith("ev3bike-params/"):
        return nominal_model(path_or_name)          # a bike parameters file: its nominal model
    file_format(data.get("format"), "format", path_or_name, FORMAT)
    no_unknown(data, "", path_or_name, MODEL_KEYS)
    name = data.get("name")
    if name is not None:
        string(name, "name", path_or_name)
    ref = data.get("params", "lego")
    if not isinstance(ref, str):
        raise ConfigError("params", "expected a name or a path", source=path_or_name)
    params_path = ref
    if ref.endswith((".yaml", ".yml")) and not os.path.isabs(ref):
        params_path = os.path.join(os.path.dirname(os.path.abspath(path_or_name)), ref)
    p = load_params(params_path)
    effects = []
    listed = data.get("effects") or []
    if not isinstance(listed, list):
        raise ConfigError("effects", "expected a list of {name: ..., parameter: value}", source=path_or_name)
    for i, entry in enumerate(listed):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ConfigError("effects[%d]" % i, "expected {name: ..., parameter: value}", source=path_or_name)
        values = {str(k): number(v, "effects[%d].%s" % (i, k), path_or_name)     # the range: the effect's
                  for k, v in entry.items() if k != "name"}
        try:
            effects.append(make_effect(entry["name"], **values))
        except ConfigError as exc:
            raise ConfigError("effects[%d]" % i, "%s: %s" % (exc.key, exc.problem), source=path_or_name)
    speed = data.get("speed_mps")
    if speed is not None:
        speed = number(speed, "speed_mps", path_or_name, 0.0, MAX_SPEED_MPS, low_open=True)
    return LabModel(p, speed, effects, name=name, params_ref=ref)


def save_model(model, path, fit=None):
    """Write ``model`` as YAML (format ``ev3bike-model/1``); ``fit``: an optional ``fit`` section
    (per effect: its fitted parameter, standard error, held-out reduction, log) kept for the reader."""
    data = model.to_dict()
    if fit:
        data["fit"] = fit
    from ev3bike.outputs import write_text
    write_text(path, MODEL_HEADER + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    return path
