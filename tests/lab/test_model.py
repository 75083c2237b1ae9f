"""The lab's model file: round trip, errors naming the key, what the simulated bike reads."""
import os

import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.lab.add import write_model
from ev3bike.physics.model import load_model, nominal_model
from ev3bike.physics.effects import make_effect

SEED = os.path.join(os.path.dirname(__file__), "..", "..", "ev3bike", "physics", "data", "lego.yaml")


def test_round_trip(tmp_path):
    m = nominal_model().with_effect(make_effect("deadzone", width=0.07)).with_effect(make_effect("lag", tau_s=0.02))
    p = write_model(m, str(tmp_path / "m.yaml"))
    back = load_model(p)
    assert back.effect_names() == ["deadzone", "lag"]
    assert back.effects[0].width == pytest.approx(0.07) and back.speed_mps == pytest.approx(0.531)
    # "add the effect" = one more entry; replacing keeps one entry per effect
    assert back.with_effect(make_effect("deadzone", width=0.1)).effect_names() == ["lag", "deadzone"]
    from ev3bike.sim.backend import load_model as sim_load
    params, effects = sim_load(p)
    assert [e.name for e in effects] == ["deadzone", "lag"]


def test_names_and_params_files():
    assert load_model(None).effects == [] and load_model("lego").effects == []
    assert load_model(SEED).effects == []


@pytest.mark.parametrize("text,key", [
    ("format: other/1\n", "format"),
    ("format: ev3bike-model/1\neffects:\n- {name: nosuch}\n", "nosuch"),
    ("format: ev3bike-model/1\neffects:\n- {name: lag, tau_s: fast}\n", "tau_s"),
    ("format: ev3bike-model/1\neffects:\n- lag\n", "effects[0]"),
    ("format: ev3bike-model/1\nspeed_mps: quick\n", "speed_mps"),
])
def test_errors_name_the_key(tmp_path, text, key):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_model(str(p))
    assert key in str(exc.value)


def test_missing_file():
    with pytest.raises(UserError):
        load_model("/nonexistent/model.yaml")
