"""A design from the lab's model of a ride (``ev3bike design MODEL.yaml``, a file ``ev3bike lab add --out`` wrote).

The lab's model is the bike's parameters plus the physical effects the lab found
(``ev3bike.physics.model``). Each effect goes where its physics says:

- **into the design model** (linear, so the LQR and the predictor can hold them):
  ``gain`` (the steer torque per duty is ``gain`` times the model's: ``B -> gain B``)
  and ``delay`` (the duty acts ``delay_s`` later on top of the brick's latency: the
  design's latency grows by it, ticks of it as past duties in the state,
  ``ev3bike.design.delay``);
- **an onboard compensation** the gains file switches on (nonlinear, no linear
  design holds them; ``controller`` section, ``ev3bike.onboard.controller``):
  ``deadzone`` (the motor gives no torque for ``|u| < width``: the brick adds
  ``width`` in the direction of the law's duty, the dead zone's inverse) and
  ``coulomb`` (dry friction opposes the steer rate with ``torque_nm``: the brick
  adds ``torque_nm / k`` of duty in the direction of the estimated steer rate,
  a friction feed-forward; ``k`` the motor's torque at full duty);
- **not used**, with the reason printed: ``backlash`` (play: no inverse without a
  fork sensor), ``lag`` and ``speed`` (they would change the state; not yet),
  ``battery`` (needs the ride's voltage), the gyro effects (the brick's
  calibration and the noise model carry them), ``saturation`` (the clip is there).
"""
import numpy as np

from ev3bike.errors import UserError

#: effect name -> why the design does not use it
NOT_USED = {
    "backlash": "steer play has no inverse without a sensor on the fork",
    "lag": "an actuator lag would add a state to the design; not supported yet",
    "speed": "the schedule already designs at every speed",
    "battery": "needs the ride's battery voltage; use the gain effect",
    "gyro_bias": "the brick's calibration removes the offset",
    "gyro_scale": "a sensor scale error: fix output_matrix's gyro gain in the parameters",
    "saturation": "the duty is clipped to [-1, 1] already",
}

#: the ``controller`` section's compensation keys and their ranges (duty fractions)
COMPENSATION_KEYS = ("deadzone", "friction_duty")


def is_model_file(path):
    """True when ``path`` is a lab model file (``format: ev3bike-model/1``), not a parameters file."""
    import os
    from ev3bike.errors import ConfigError
    from ev3bike.onboard.safe_yaml import load_yaml, read_bytes
    if not path.endswith((".yaml", ".yml")) or not os.path.isfile(path):
        return False
    try:
        # the bounded reader every file takes: a hostile file is refused by the loader that owns it
        data = load_yaml(read_bytes(path), path)
    except ConfigError:
        return False
    return isinstance(data, dict) and str(data.get("format", "")).startswith("ev3bike-model/")


class ModelDesign(object):
    """What a lab model changes in the design: ``gain``, ``extra_delay_s``, ``compensation``, ``notes``."""

    def __init__(self, model):
        self.model = model
        self.gain = 1.0
        self.extra_delay_s = 0.0
        self.compensation = {}
        self.notes = []
        motor = model.params.motor
        for e in model.effects:
            v = e.values
            if e.name == "gain":
                self.gain *= float(v["gain"])
                self.notes.append("gain %.4g: the steer torque per duty in the design model" % v["gain"])
            elif e.name == "delay":
                self.extra_delay_s += float(v["delay_s"])
                self.notes.append("delay %.4g s: added to the design's latency" % v["delay_s"])
            elif e.name == "deadzone":
                self.compensation["deadzone"] = float(v["width"])
                self.notes.append("deadzone %.4g: the brick adds it to the duty (dead-zone inverse)" % v["width"])
            elif e.name == "coulomb":
                if motor is None:
                    raise UserError("the model's bike has no steer_motor: a friction feed-forward needs its k")
                duty = float(v["torque_nm"]) / motor.k
                self.compensation["friction_duty"] = duty
                self.notes.append("coulomb %.4g N m: the brick adds %.4g of duty along the steer rate "
                                  "(friction feed-forward)" % (v["torque_nm"], duty))
            else:
                self.notes.append("%s: not used (%s)" % (e.name, NOT_USED.get(e.name, "no design rule for it")))
        if not 0.2 <= self.gain <= 5.0:
            raise UserError("the model's actuator gain %.4g is outside 0.2..5: refit it before designing" % self.gain)

    def state_space(self, params, v):
        """The bike's state space at ``v`` with the model's actuator gain on ``B``."""
        from ev3bike.physics import state_space
        ss = state_space(params, v)
        if self.gain == 1.0:
            return ss
        return _Scaled(ss, self.gain)


class _Scaled(object):
    """A state space with ``B`` scaled (the rest as given)."""

    def __init__(self, ss, gain):
        self._ss = ss
        self.B = np.asarray(ss.B, dtype=float) * gain

    def __getattr__(self, name):
        return getattr(self._ss, name)
