"""Broken parameters and lab-model files: one line naming the key, no traceback.

Before the fix: ``mass: 1e300`` was a LinAlgError, ``wheelbase: 1e300`` an OverflowError,
a 400-digit integer an OverflowError, deep nesting a RecursionError; a model file's
``speed_mps: .nan``, ``name: [deadzone]`` and binary content were tracebacks, and its
unknown keys (``effect:`` for ``effects:``) and ``speed_mps: -1`` were accepted.
"""
import io
import os
import re
import warnings
from contextlib import redirect_stderr, redirect_stdout

import pytest

from ev3bike.cli import main
from ev3bike.errors import ConfigError
from ev3bike.physics import load_params
from ev3bike.physics.model import load_model
from ev3bike.physics.params import DATA_DIR

BENCH = open(os.path.join(DATA_DIR, "benchmark.yaml")).read()
MODEL = ("format: ev3bike-model/1\nname: nominal+deadzone\nparams: lego\nspeed_mps: 0.531\n"
         "effects:\n  - {name: deadzone, width: 0.08}\n")


def setting(text, key, value):
    new, n = re.subn(r"(?m)^(\s*%s:)\s*[^#\n]*" % key, r"\g<1> %s" % value, text, count=1)
    assert n == 1, key
    return new


def run(argv):
    err = io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # a RuntimeWarning would be printed before the error line
        with redirect_stderr(err), redirect_stdout(io.StringIO()):
            status = main(argv)
    return status, err.getvalue()


@pytest.mark.parametrize("key,value,words", [
    ("mass", "1.0e+300", "1e+300 is out of range (0, 1e+06]"),       # SI: no bike is this large
    ("wheelbase", "1.0e+300", "1e+300 is out of range (0, 1e+06]"),
    ("wheelbase", "9" * 400, "400 digits"),
    ("wheelbase", "[" * 5000 + "]" * 5000, "nested more than"),
])
def test_a_bad_parameters_file_is_one_line(tmp_path, key, value, words):
    path = str(tmp_path / "bike.yaml")
    with open(path, "w") as f:
        f.write(setting(BENCH, key, value))
    for argv in (["model", path], ["design", path, "--out", str(tmp_path / "g.yaml")]):
        status, err = run(argv)
        assert status == 2 and len(err.strip().splitlines()) == 1, err
        assert words in err


def test_an_unreadable_parameters_file_is_one_line(tmp_path):
    path = tmp_path / "bike.yaml"
    path.write_text(BENCH)
    path.chmod(0)
    # root reads any file; /proc/self/mem is a file whose read fails for root too (EIO at offset 0)
    target = "/proc/self/mem" if os.geteuid() == 0 else str(path)
    with pytest.raises(ConfigError, match="cannot read"):
        load_params(target)


@pytest.mark.parametrize("change,key,words", [
    (("speed_mps: 0.531", "speed_mps: .nan"), "speed_mps", "expected a finite number"),
    (("speed_mps: 0.531", "speed_mps: -1"), "speed_mps", "-1.0 is out of range (0, 50]"),
    (("name: nominal+deadzone", "name: [deadzone]"), "name", "expected a string"),
    (("effects:", "effect:"), "effect", "unknown key (expected one of: format, name, params, speed_mps, effects"),
    (("width: 0.08", "width: .inf"), "effects[0].width", "finite"),
    (("{name: deadzone,", "{name: [deadzone],"), "effects[0]", "expected"),
])
def test_a_bad_model_file_is_refused_naming_the_key(tmp_path, change, key, words):
    path = tmp_path / "m.yaml"
    assert change[0] in MODEL
    path.write_text(MODEL.replace(*change))
    with pytest.raises(ConfigError) as info:
        load_model(str(path))
    assert info.value.key == key and words in info.value.problem


def test_a_binary_model_file_is_one_line(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(ConfigError, match="binary"):
        load_model(str(path))
    path.write_bytes(MODEL.encode().replace(b"nominal", b"nomin\xe0l"))
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_model(str(path))


def test_the_good_model_still_loads(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(MODEL)
    m = load_model(str(path))
    assert m.effect_names() == ["deadzone"] and m.speed_mps == 0.531
