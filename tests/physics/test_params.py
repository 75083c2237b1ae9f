"""Parameters files: bad input is refused with one line naming the key."""
import copy
import os
import subprocess
import sys

import pytest
import yaml

from ev3bike.errors import ConfigError
from ev3bike.physics import load_params, parse_params
from ev3bike.physics.params import DATA_DIR


@pytest.fixture(scope="module")
def lego_doc():
    with open(os.path.join(DATA_DIR, "lego.yaml")) as handle:
        return yaml.safe_load(handle)


def refuse(doc, key_fragment, problem_fragment):
    with pytest.raises(ConfigError) as err:
        parse_params(doc, source="test.yaml")
    assert key_fragment in err.value.key, err.value
    assert problem_fragment in str(err.value), err.value
    assert "\n" not in str(err.value)


def edited(doc, path, value=None, delete=False):
    doc = copy.deepcopy(doc)
    node = doc
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


def test_the_shipped_sets_load():
    for name in ("lego", "benchmark"):
        p = load_params(name)
        assert p.name == name and len(p.sha256) == 64


def test_missing_key(lego_doc):
    refuse(edited(lego_doc, ["wheelbase"], delete=True), "wheelbase", "missing")


def test_unknown_key(lego_doc):
    # the message lists the keys the section knows (a block-built body: its tilt and blocks, no inertia tensor)
    refuse(edited(lego_doc, ["bodies", "rear_frame", "colour"], "red"), "bodies.rear_frame.colour",
           "unknown key (expected one of: mass, com, tilt_deg, inertia, blocks)")


def test_negative_mass(lego_doc):
    refuse(edited(lego_doc, ["bodies", "front_frame", "mass"], -0.1), "bodies.front_frame.mass",
           "-0.1 is out of range (0, 1e+06]")


def test_nan(lego_doc):
    refuse(edited(lego_doc, ["trail"], float("nan")), "trail", "finite")


def test_text_where_a_number_belongs(lego_doc):
    refuse(edited(lego_doc, ["steer_motor", "beta"], "small"), "steer_motor.beta", "expected a number")


def test_non_positive_definite_inertia():
    with open(os.path.join(DATA_DIR, "benchmark.yaml")) as handle:
        doc = yaml.safe_load(handle)
    doc["bodies"]["rear_frame"]["inertia"] = [[9.2, 0, 12.0], [0, 11, 0], [12.0, 0, 2.8]]
    refuse(doc, "bodies.rear_frame.inertia", "not positive definite")


def test_asymmetric_bike(lego_doc):
    refuse(edited(lego_doc, ["bodies", "rear_frame", "com"], [0.07, 0.01, -0.1]), "bodies.rear_frame.com[1]", "symmetric")


def test_bad_block_shape(lego_doc):
    doc = copy.deepcopy(lego_doc)
    doc["bodies"]["rear_frame"]["blocks"][0]["shape"] = "sphere"
    refuse(doc, "bodies.rear_frame.blocks[0].shape", "must be one of")


def test_wrong_format(lego_doc):
    refuse(edited(lego_doc, ["format"], "ev3bike-params/9"), "format", "expected")


def test_unknown_name():
    with pytest.raises(ConfigError) as err:
        load_params("tandem")
    assert "unknown parameter set 'tandem'" in str(err.value)


def test_user_file_round_trip(tmp_path, lego_doc):
    doc = edited(lego_doc, ["trail"], 0.03)
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(doc))
    p = load_params(str(path))
    assert p.trail == 0.03 and p.source == str(path)


@pytest.mark.parametrize("content,fragment", [
    ("format: ev3bike-params/1\nname: x\n", "wheelbase: missing"),
    ("[unclosed", "not valid YAML"),
])
def test_cli_refuses_in_one_line(tmp_path, content, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    run = subprocess.run([sys.executable, "-m", "ev3bike.cli", "model", str(path)], capture_output=True, text=True)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], run.stderr


@pytest.mark.parametrize("args,fragment", [
    (["model", "lego", "--speed", "1e300"], "--speed"),
    (["model", "lego", "--speed", "nan"], "--speed"),
    (["model", "/"], "not a file"),
    (["design", "lego", "--speed", "1e200"], "--speed"),
    (["design", "lego", "--speeds", "0.3,,0.5"], "empty entry"),
])
def test_cli_refuses_bad_arguments_in_one_line(args, fragment):
    run = subprocess.run([sys.executable, "-m", "ev3bike.cli"] + args, capture_output=True, text=True)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], run.stderr


def _gains_doc():
    with open(os.path.join(os.path.dirname(DATA_DIR), "..", "..", "gains", "thesis.yaml")) as handle:
        return yaml.safe_load(handle)


@pytest.mark.parametrize("params_edit,gains_edit,problem", [
    # a number out of its range: "VALUE is out of range [low, high]" (an open end in round brackets)
    ((["wheelbase"], -1.0), (["sample_time_s"], -1.0), r"-1\.0 is out of range [\[(][-0-9.e+]+, [-0-9.e+]+[\])]$"),
    # a key neither file has: named, and the keys its section has listed
    ((["sensors", "gyro_gian"], 1.0), (["machine", "gyro_gian"], 1.0), r"unknown key \(expected one of: \w+, "),
    # a section that is not a mapping
    ((["steer_motor"], [1, 2]), (["machine"], [1, 2]), r"expected a mapping, got list"),
    ((["bodies"], None), (["hardware"], None), r"expected a mapping, got nothing"),
    # a required key left out
    ((["trail"], "DELETE"), (["sample_time_s"], "DELETE"), r"missing"),
    # a matrix of the wrong shape
    ((["design", "Q"], [[1, 0], [0, 1]]), (["output_matrix"], [[1, 0], [0, 1]]), r"expected \dx\d numbers"),
])
def test_the_parameters_and_the_gains_loaders_word_a_fault_alike(lego_doc, params_edit, gains_edit, problem):
    """One wording of each fault (the checks of ev3bike.onboard.schema): the same fault in a parameters
    file and in a gains file is one line of the same shape, naming the key."""
    import re

    from ev3bike.onboard.gains import parse_gains
    messages = []
    for doc, (path, value), parse in ((lego_doc, params_edit, parse_params), (_gains_doc(), gains_edit, parse_gains)):
        changed = edited(doc, path, delete=True) if value == "DELETE" else edited(doc, path, value)
        with pytest.raises(ConfigError) as err:
            parse(changed, "test.yaml")
        assert err.value.key.startswith(".".join(path[:1])) and "\n" not in str(err.value), err.value
        messages.append(err.value.problem)
    assert all(re.match(problem, m) for m in messages), messages


def test_a_matrix_row_of_the_wrong_length_is_named_by_its_row(lego_doc):
    """Both loaders name the row (``design.Q[2]``, ``output_matrix[1]``), not only the matrix."""
    from ev3bike.onboard.gains import parse_gains
    q = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0], [0, 0, 0, 1.0]]
    refuse(edited(lego_doc, ["design", "Q"], q), "design.Q[2]", "expected 4x4 numbers (a row of 4)")
    with pytest.raises(ConfigError) as err:
        parse_gains(edited(_gains_doc(), ["output_matrix"], [[1.0, 0, 0, 0], [0, 1.0, 0]]), "t.yaml")
    assert err.value.key == "output_matrix[1]" and "a row of 4" in err.value.problem


def test_the_text_forms_line_pattern_is_compiled_at_its_first_use_not_at_import():
    """A ride's parameters file imports ev3bike.physics.meijaard (``is_meijaard_document``), whose line
    pattern's compile was most of that import (1.4 M instructions of a first ride): it is compiled by
    ``re`` when a text file is first read. The text form reads as before."""
    code = ("import re\n"
            "compiled = []\n"
            "real = re.compile\n"
            "re.compile = lambda *a, **k: (compiled.append(a[0]), real(*a, **k))[1]\n"
            "import ev3bike.physics.meijaard\n"
            "print(len(compiled))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "0"
    from ev3bike.physics import meijaard
    text = "w = 1.02\n# a comment\n\nc = 0.08+/-0.01\n  lam = 3.1416e-1 +/- nan\n"
    assert meijaard.read_benchmark_text(text, "b.txt") == {"w": 1.02, "c": 0.08, "lam": 0.31416}
    with pytest.raises(ConfigError, match="line 2: expected 'name = value'"):
        meijaard.read_benchmark_text("w = 1\nw: 2\n", "b.txt")
