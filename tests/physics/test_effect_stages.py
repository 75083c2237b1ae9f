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


def _float_and_array_hooks_agree(effect, rng):
    """One bike's hooks through ``n`` substeps with the signals as Python floats and as 0-d arrays
    (the form numpy's Plant.step gives one bike): the same numbers, states included. The float
    context has no fork state (``x`` None), so a float hook that read it would fail here."""
    import math
    edges = []
    for name in ("width", "limit"):
        if name in effect.values:
            w = effect.values[name]
            edges += [w, -w, math.nextafter(w, 1.0), math.nextafter(-w, -1.0), math.nextafter(w, 0.0),
                      math.nextafter(-w, 0.0)]
    values = edges + [0.0, 1.0, -1.0, 1e-300, -1e-300] + rng.uniform(-1.2, 1.2, 300).tolist()
    n_states = effect.n_states
    s_float, s_array = np.zeros(n_states), np.zeros(n_states)
    effect.initial_states(s_float, np.zeros(4))
    effect.initial_states(s_array, np.zeros(4))
    for i, u in enumerate(values):
        t, rate, bv = 0.001 * i, float(rng.normal(scale=2.0)), float(rng.uniform(6.5, 8.5))
        float_ctx = Context(0.001, t, 0.5, bv, None, rate, u)
        array_ctx = Context(0.001, np.asarray(t), np.asarray(0.5), np.asarray(bv), np.zeros(4), np.asarray(rate),
                            np.asarray(u))
        pairs = [(effect.duty(u, s_float, float_ctx), effect.duty(np.asarray(u), s_array, array_ctx)),
                 (effect.steer_torque(0.0, s_float, float_ctx), effect.steer_torque(0.0, s_array, array_ctx)),
                 (effect.gyro(rate, s_float, float_ctx), effect.gyro(np.asarray(rate), s_array, array_ctx)),
                 (effect.model_speed(0.5, float_ctx), effect.model_speed(np.asarray(0.5), array_ctx))]
        effect.advance(s_float, float_ctx)
        effect.advance(s_array, array_ctx)
        for got, want in pairs:
            assert isinstance(got, float) or type(got) is np.float64, (effect, type(got))
            assert float(got) == float(want), (effect, u, got, want)
        assert s_float.tobytes() == s_array.tobytes(), effect


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_each_effects_hooks_take_floats_and_give_their_array_forms_numbers(name):
    """``float_hooks`` (every library effect): the simulated bike's plain-float substeps
    (``Plant.step_floats``) call the hooks with floats; they must give the numbers of the array
    form to the bit, or the rides would change with the path."""
    cls = EFFECTS[name]
    assert cls.float_hooks
    rng = np.random.default_rng(7)
    sizes = [{}] + [{p.name: p.lower} for p in cls.parameters if p.lower is not None] \
        + [{p.name: p.upper} for p in cls.parameters]
    for values in sizes:
        effect = make_effect(name, **values)
        if effect.steer_play is not None:
            continue                  # two bodies: numpy's Plant.step, no float substeps
        _float_and_array_hooks_agree(effect, rng)


@pytest.mark.parametrize("name", sorted(n for n, cls in EFFECTS.items() if issubclass(cls, TorqueEffect)))
def test_a_torque_effects_friction_of_a_rate_is_its_friction_nm(name):
    """``friction_of_rate()`` (what Plant.step_floats asks at each substep where the torque is the
    substep's only hook) gives ``friction_nm``'s float, and its array form's, to the bit: a Python
    float for a Python float, at every size of the effect, rates from subnormal to saturating."""
    import math
    cls = EFFECTS[name]
    rng = np.random.default_rng(11)
    rates = ([0.0, -0.0, 5e-324, -5e-324, 1e-300, 19.0, -19.0, 1e3, -1e3, math.inf, -math.inf]
             + rng.normal(scale=0.05, size=3000).tolist() + rng.normal(scale=2.0, size=3000).tolist())
    for values in [{}] + [{p.name: p.upper} for p in cls.parameters]:
        effect = make_effect(name, **values)
        friction = effect.friction_of_rate()
        array = np.asarray(effect.friction_nm(np.array(rates)), dtype=float)
        for rate, want in zip(rates, array.tolist()):
            got = friction(rate)
            assert type(got) is float and got == want and math.copysign(1.0, got) == math.copysign(1.0, want), \
                (name, values, rate, got, want)
            assert got == effect.friction_nm(rate), (name, rate)


def test_a_torque_effects_friction_of_a_rate_is_its_method_by_default():
    class Viscous(TorqueEffect):
        def friction_nm(self, rate):
            return np.float64(0.25) * rate              # a numpy float: the function gives a Python one
    friction = Viscous().friction_of_rate()
    assert type(friction(0.5)) is float and friction(0.5) == 0.125


def test_an_effect_outside_the_library_keeps_the_fork_state_in_the_array():
    """An effect that does not say it takes floats (a test's hidden physics reads ``ctx.x``) gets
    the fork's states in the state array on every substep: its plain-float ride is numpy's, to
    rounding (the map is the same; numpy's products round otherwise)."""
    from ev3bike.physics.plant import Plant
    from ev3bike.testing.hidden_effects import SteerSpring
    spring = SteerSpring(stiffness_nm_per_rad=0.3)
    assert not spring.float_hooks
    plant = Plant(load_params("lego"), [spring])
    assert not plant.float_hooks and plant.reads_battery
    x = [0.01, 0.2, 0.0, 0.0]
    s = plant.initial_state(x)
    floats = plant.step_floats(x, 0.0, 0.5, 0.01, s=s)
    array = plant.step(plant.initial_state(x), 0.0, 0.5, 0.01)[:4]
    assert np.max(np.abs(np.array(floats) - array)) < 1e-15
    free = Plant(load_params("lego")).step_floats(x, 0.0, 0.5, 0.01)
    assert np.max(np.abs(np.array(free) - np.array(floats))) > 1e-6      # the spring acted
