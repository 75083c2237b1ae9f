"""``benchmarks/design_search.py --ride``: the weights string and the parameters copy it designs from.

The rides themselves take minutes (docs/design.md, "Searching the weights", names the command);
these check, in seconds, that a string of weights reaches ``ev3bike design`` as the search's own
settings (``settings_of``), and that a malformed one is refused with one line naming its field.
"""
import os

import numpy as np
import pytest
import yaml

from ev3bike.design.schedule import DesignSettings  # noqa: E402
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.physics import load_params  # noqa: E402

from benchmark_modules import load

design_search = load("design_search")

ROW2 = "53.8,161.7,0.003,0.995;0.657;7.0e-8,4.6e-9;1"


def test_the_tables_string_parses_to_the_searchs_keys():
    c = design_search.parse_weights(ROW2)
    assert c == {"Q": [53.8, 161.7, 0.003, 0.995], "duty_change_weight": 0.657,
                 "torque_noise_power": [7.0e-8, 4.6e-9], "gyro_Rn_scale": 1.0}
    assert sorted(c) == sorted(design_search.candidate(__import__("random").Random(1)))
    assert design_search.parse_weights(" default ") == "default"


@pytest.mark.parametrize("text, field", [
    ("53.8,161.7,0.003;0.657;7.0e-8,4.6e-9;1", "Q"),
    ("53.8,161.7,0.003,0.995;0.657;7.0e-8,x;1", "torque_noise_power"),
    ("53.8,161.7,0.003,0.995;-0.1;7.0e-8,4.6e-9;1", "duty_change_weight"),
    ("53.8,161.7,0.003,0.995;0.657;7.0e-8,4.6e-9;0", "gyro_Rn_scale"),
    ("53.8,161.7,0.003,0.995;nan;7.0e-8,4.6e-9;1", "duty_change_weight"),
    ("53.8,161.7,0.003,0.995;0.657;7.0e-8,4.6e-9", "4 ';'-separated fields"),
])
def test_a_malformed_string_is_refused_in_one_line_naming_the_field(text, field):
    with pytest.raises(UserError) as err:
        design_search.parse_weights(text)
    assert field in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("scale", [1.0, 0.7, 2.5])
def test_the_parameters_copy_designs_with_the_searchs_settings(tmp_path, scale):
    c = design_search.parse_weights("2.92,242,3.18,0.232;0.199;3.3e-8,7.4e-8;%g" % scale)
    path = design_search.params_copy(c, str(tmp_path))
    got = DesignSettings.from_params(load_params(path))
    want = design_search.settings_of(c, DesignSettings.from_params(load_params("lego")))
    for key in ("Q", "R", "Qn", "Rn"):
        np.testing.assert_allclose(getattr(got, key), getattr(want, key), rtol=1e-12, atol=0, err_msg=key)
    assert (got.latency_s, got.duty_change_weight) == (want.latency_s, 0.199)
    # the rest of the file is lego's: the bike and the schedule's speeds
    lego = load_params("lego")
    assert load_params(path).design.speeds == lego.design.speeds
    assert load_params(path).sensors == lego.sensors


def test_a_gyro_scale_below_the_quantisation_is_refused_before_a_file_is_written(tmp_path):
    c = design_search.parse_weights("10,50,10,1;0.12;2e-8,2e-8;0.3")
    with pytest.raises(UserError) as err:
        design_search.params_copy(c, str(tmp_path))
    assert "gyro_Rn_scale" in str(err.value) and "\n" not in str(err.value)
    assert os.listdir(str(tmp_path)) == []


@pytest.mark.slow          # two `ev3bike design` runs: ~3 s CPU each, 17 s wall at load 13
def test_the_defaults_weights_as_a_string_design_the_default_gains(tmp_path):
    """Through ``ev3bike design``: the default's weights written as a string (lego.yaml's new_design, its
    duty-change weight, gyro scale 1) give the gains file ``ev3bike design lego`` gives."""
    as_string, _ = design_search.design_gains("10,50,10,1;0.12;2e-8,2e-8;1", str(tmp_path))
    default, _ = design_search.design_gains("default", str(tmp_path))
    with open(as_string) as f:
        a = yaml.safe_load(f)["schedule"]
    with open(default) as f:
        b = yaml.safe_load(f)["schedule"]
    assert [e["speed_mps"] for e in a] == [e["speed_mps"] for e in b] and len(a) == 9
    for ea, eb in zip(a, b):
        for key in ("K", "K_u", "L"):
            np.testing.assert_allclose(ea[key], eb[key], rtol=1e-9, atol=1e-12, err_msg=key)


THESIS_WEIGHTS_2MS = "10,5,10,1;0;1e-7,1e-7;1"    # the thesis's Q, R, torque noise, with the brick's 2 ms latency


def test_a_mixed_schedule_has_the_low_weights_below_the_speed_and_the_others_above(tmp_path):
    """``--low W --below 0.5``: the gains file's entries below 0.5 m/s are the design of W's settings at that
    speed, the others the ``--ride`` weights', as ``design_at`` gives them (not a copy of one or the other)."""
    from ev3bike.design.schedule import design_at
    from ev3bike.physics import state_space
    gains, upper = design_search.mixed_gains("default", THESIS_WEIGHTS_2MS, 0.5, str(tmp_path))
    with open(gains) as f:
        entries = yaml.safe_load(f)["schedule"]
    lego = load_params("lego")
    lower = design_search.weights_settings(THESIS_WEIGHTS_2MS, lego)
    assert lower.duty_change_weight == 0.0 and lower.latency_s == upper.latency_s == 0.002
    sides = set()
    for e in entries:
        v = e["speed_mps"]
        want = design_at(state_space(lego, v), lower if v < 0.5 else upper, v)
        other = design_at(state_space(lego, v), upper if v < 0.5 else lower, v)
        np.testing.assert_allclose(e["K"], want.K.ravel(), rtol=1e-9)
        np.testing.assert_allclose(e["L"], want.L, rtol=1e-9)
        assert not np.allclose(e["K"], other.K.ravel(), rtol=1e-3)
        sides.add(v < 0.5)
    assert sides == {True, False}


def test_a_mixed_schedule_of_two_laws_is_refused_in_one_line(tmp_path):
    with pytest.raises(UserError) as err:
        design_search.mixed_gains("default", "thesis", 0.5, str(tmp_path))
    assert "one law" in str(err.value) and "\n" not in str(err.value)
    assert os.listdir(str(tmp_path)) == []


def test_ride_leaves_no_scratch_directory(tmp_path, monkeypatch, capsys):
    """``--ride`` works in a scratch directory of parameters and gains copies and ride logs; it is removed
    also when a design is refused half-way (here the gyro scale below the quantisation, after mkdtemp)."""
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert design_search.main(["--ride", "10,50,10,1;0.12;2e-8,2e-8;0.3", "--jobs", "1"]) == 2
    assert "gyro_Rn_scale" in capsys.readouterr().err
    assert os.listdir(str(tmp_path)) == []
