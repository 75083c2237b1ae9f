"""The effects library: parameters, parser, and the lab's tick-level forms against the plant's hooks."""
import numpy as np
import pytest

from ev3bike.errors import ConfigError
from ev3bike.physics import Plant, load_params
from ev3bike.physics.effectbase import Context
from ev3bike.physics.effects import EFFECTS, make_effect, parse_effect


def test_library_has_the_issue_list():
    assert set(EFFECTS) == {"deadzone", "coulomb", "backlash", "delay", "lag", "gain", "battery",
                            "saturation", "gyro_bias", "gyro_scale", "speed"}
    for name, cls in EFFECTS.items():
        assert cls.story and cls.signature and cls.title, name
        for p in cls.parameters:
            assert p.lower <= p.default <= p.upper and p.unit
            lo, hi = cls.search[p.name]
            assert p.lower <= lo < hi <= p.upper


def test_parse_effect():
    e = parse_effect("deadzone:width=0.1")
    assert e.name == "deadzone" and e.width == 0.1
    assert parse_effect(e.spec()).values == e.values
    assert parse_effect("lag").tau_s == EFFECTS["lag"]().tau_s
    with pytest.raises(ConfigError) as exc:
        parse_effect("nosuch:x=1")
    assert "nosuch" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        parse_effect("deadzone:width=2")
    assert "width" in str(exc.value)
    with pytest.raises(ConfigError):
        parse_effect("deadzone:size=0.1")
    with pytest.raises(ConfigError):
        parse_effect("deadzone:width=abc")


def _tick_average_of_hook(effect, u, dt=0.01, n_sub=100):
    """Average over each tick of the plant hook, stepped at dt/n_sub with u held per tick."""
    states = np.zeros(effect.n_states)
    out = []
    h = dt / n_sub
    for k, uk in enumerate(u):
        acc = 0.0
        for i in range(n_sub):
            ctx = Context(h, k * dt + i * h, 0.5, 7.5, np.zeros(4), 0.0, uk)
            acc += float(effect.duty(np.array(uk), states, ctx))
        out.append(acc / n_sub)
    return np.array(out)


@pytest.mark.parametrize("spec", ["lag:tau_s=0.03", "delay:delay_s=0.025", "deadzone:width=0.08",
                                  "saturation:limit=0.2", "gain:gain=0.8", "battery:v_ref=9"])
def test_tick_level_duty_is_the_tick_average_of_the_hook(spec):
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-0.4, 0.4, 20), 3)
    e = parse_effect(spec)
    # the delay line is sized for the plant's substeps (>= 0.5 ms); a 0.1 ms check step needs a longer one
    if e.name == "delay":
        e.min_substep_s = 0.0001
        e.n_states = 1 + int(np.ceil(e.delay_s / e.min_substep_s))
    fine = _tick_average_of_hook(e, u)
    tick = parse_effect(spec).duty_sequence(u, 0.01, 7.5)
    assert np.max(np.abs(fine - tick)) < 2e-3


def test_gyro_effects_invert():
    t = np.linspace(0, 30, 50)
    r = np.sin(t)
    for spec in ("gyro_bias:rate_dps_per_s=0.05", "gyro_scale:scale=1.2"):
        e = parse_effect(spec)
        assert np.allclose(e.gyro_correct(e.gyro_forward(r, t), t), r)
        ctx = Context(0.0, t, 0.5, None, None, None, None)
        assert np.allclose(e.gyro(r, None, ctx), e.gyro_forward(r, t))


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_every_effect_runs_in_the_plant_batched(name):
    p = load_params("lego")
    plant = Plant(p, effects=[make_effect(name)])
    s = plant.initial_state(np.array([0.01, 0.0, 0.0, 0.0]), batch=3)
    u = np.array([0.3, -0.2, 0.05])
    for k in range(10):
        s = plant.step(s, u, 0.531, 0.01, t=0.01 * k, battery_v=7.6)
    angle, gyro = plant.measure(s, t=0.1)
    assert angle.shape == (3,) and np.all(np.isfinite(gyro))


def test_coulomb_opposes_steering():
    p = load_params("lego")
    free = Plant(p)
    fric = Plant(p, effects=[make_effect("coulomb", torque_nm=0.01)])
    a = free.step(free.initial_state(), 0.3, 0.531, 0.05)
    b = fric.step(fric.initial_state(), 0.3, 0.531, 0.05)
    assert 0 < b[3] < a[3]          # the steer turns more slowly against friction


def test_backlash_vanishes_at_zero_width():
    # width 0 is the rigid steer in the plant (no split bodies), as the lab's null says
    p = load_params("lego")
    assert Plant(p, [make_effect("backlash", width_rad=0.0)]).n_states == Plant(p).n_states
    assert Plant(p, [make_effect("backlash", width_rad=0.02)]).n_states == Plant(p).n_states + 2
