"""Every effect of the library belongs to exactly one stage and implements what the stage leaves open."""
import numpy as np
import pytest

from ev3bike.physics import effectbase
from ev3bike.physics.effectbase import STAGES, Context, GyroEffect, SpeedEffect, TorqueEffect
from ev3bike.physics.effects import EFFECTS, make_effect
from ev3bike.physics.params import load_params, params_key


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_each_effect_has_one_stage_and_implements_it(name):
    cls = EFFECTS[name]
    stages = [s for s in STAGES if issubclass(cls, s)]
    assert len(stages) == 1, (name, stages)
    stage = stages[0]
    assert stage.required, stage
    for method in stage.required:
        # a concrete method, not the stage's placeholder that raises NotImplementedError
        impl = getattr(cls, method)
        placeholder = getattr(stage, method, None)
        if placeholder is not None and method in stage.__dict__:
            assert impl is not placeholder, "%s does not implement %s.%s" % (name, stage.__name__, method)
        elif method not in stage.__dict__:
            assert callable(impl) or impl is None, (name, method)


def test_the_plant_hooks_follow_from_the_lab_forms():
    # the plant's hook is the stage's lab form: one implementation of each piece of physics
    ctx = Context(0.001, 2.0, 0.5, 8.0, np.zeros(4), np.array([0.3, -0.3]), 0.1)
    bias = make_effect("gyro_bias", rate_dps_per_s=0.1)
    assert isinstance(bias, GyroEffect)
    assert bias.gyro(np.array([0.1]), None, ctx) == pytest.approx(bias.gyro_forward(np.array([0.1]), 2.0))
    fric = make_effect("coulomb", torque_nm=0.01)
    assert isinstance(fric, TorqueEffect)
    assert fric.steer_torque(np.zeros(2), None, ctx) == pytest.approx(-fric.friction_nm(ctx.steer_rate))
    assert fric.steer_torque(np.zeros(2), None, ctx)[0] < 0 < fric.steer_torque(np.zeros(2), None, ctx)[1]
    speed = make_effect("speed", v_mps=0.3)
    assert isinstance(speed, SpeedEffect)
    assert speed.model_speed(np.array([0.5, 0.6]), ctx).tolist() == [0.3, 0.3]
    assert speed.null_value("v_mps", 0.531) == 0.531


def test_a_stage_placeholder_refuses_to_run():
    class Half(effectbase.DutyEffect):
        name = "half"
    with pytest.raises(NotImplementedError):
        Half().duty_sequence(np.zeros(3), 0.01)


def test_params_key_is_content_not_identity():
    import dataclasses
    a, b = load_params("lego"), load_params("lego")
    assert a is not b and params_key(a) == params_key(b)
    motor = dataclasses.replace(a.motor, beta=a.motor.beta * 2)
    c = dataclasses.replace(a, motor=motor)
    assert params_key(c) != params_key(a)
    assert params_key(load_params("benchmark")) != params_key(a)
