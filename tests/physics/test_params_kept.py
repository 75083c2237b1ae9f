"""The parameters reader keeps the files it checked: the same path, name and bytes give the same
result as the file read afresh (parsed and checked, kept nowhere), as new objects; one byte changed is
read and checked again; a refused file is never kept."""
import dataclasses
import os

import numpy as np
import pytest

from kept_files import copied
from ev3bike.errors import ConfigError
from ev3bike.onboard import safe_yaml
from ev3bike.onboard.safe_yaml import read_bytes
from ev3bike.physics import load_params, params as params_module
from ev3bike.physics.params import DATA_DIR, PARAMS_KEPT, params_key, resolve

LEGO = os.path.join(DATA_DIR, "lego.yaml")


def _first_read(name):
    params_module._KEPT.clear()
    return load_params(name)


def _afresh(name):
    """The content key of the file ``name`` parsed and checked now, as ``load_params`` does a file it
    has not kept, and kept nowhere (the YAML reader's kept nodes forgotten first): what a kept result
    must equal."""
    safe_yaml.clear_cache()
    path, source = resolve(name)
    return params_key(params_module._read_params(path, source, read_bytes(path, source, "parameters file")))


def _arrays_and_containers(value, found):
    """Every array, dict, list and record in ``value``, by id."""
    if isinstance(value, (np.ndarray, dict, list)) or dataclasses.is_dataclass(value):
        found[id(value)] = value
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            _arrays_and_containers(getattr(value, f.name), found)
    elif isinstance(value, dict):
        for v in value.values():
            _arrays_and_containers(v, found)
    elif isinstance(value, (list, tuple)):
        for v in value:
            _arrays_and_containers(v, found)
    return found


@pytest.mark.parametrize("name", ["lego", "benchmark"])
def test_a_file_read_again_is_the_first_read_as_new_objects(name):
    first = _first_read(name)
    again = load_params(name)
    assert len(params_module._KEPT) == 1
    # every number and name (params_key: the canonical bytes of all fields), the file's hash and document
    assert params_key(again) == params_key(first) == _afresh(name)
    assert again.sha256 == first.sha256 and again.raw == first.raw
    assert again.source == first.source == name
    shared = set(_arrays_and_containers(first, {})) & set(_arrays_and_containers(again, {}))
    assert not shared


def test_what_a_caller_changes_does_not_reach_the_next_read():
    expected = _afresh("lego")
    first = _first_read("lego")
    first.bodies["rear_wheel"].inertia[0, 0] = 99.0      # arrays and dicts are the caller's to change
    first.raw["wheelbase"] = 9.0
    again = load_params("lego")
    assert params_key(again) == expected and again.raw["wheelbase"] != 9.0
    assert again.bodies["rear_wheel"].inertia[0, 0] != 99.0


def test_one_byte_changed_is_read_and_checked_again(tmp_path):
    path, text = copied(LEGO, tmp_path)
    before = _first_read(path)
    line = next(l for l in text.splitlines() if l.startswith("wheelbase:"))
    value = line.split()[1]
    changed = value[:-1] + ("1" if value[-1] != "1" else "2")          # its last digit
    with open(path, "w") as f:
        f.write(text.replace(line, line.replace(value, changed, 1), 1))
    assert load_params(path).wheelbase == float(changed) != before.wheelbase
    with open(path, "w") as f:
        f.write(text.replace(line, line.replace(value, "-" + value, 1), 1))     # out of range
    kept = dict(params_module._KEPT)
    for _ in range(2):
        with pytest.raises(ConfigError) as info:
            load_params(path)
        assert "wheelbase" in str(info.value) and "\n" not in str(info.value)
    assert params_module._KEPT == kept
    with open(path, "w") as f:
        f.write(text)
    assert params_key(load_params(path)) == params_key(before) == _afresh(path)


def test_the_same_bytes_by_name_and_by_path_keep_their_own_source():
    by_name = _first_read("lego")
    by_path = load_params(LEGO)
    assert by_name.source == "lego" and by_path.source == LEGO
    assert params_key(by_name) == params_key(by_path)


def test_only_the_last_few_files_are_kept(tmp_path):
    params_module._KEPT.clear()
    with open(LEGO) as f:
        text = f.read()
    for i in range(3 * PARAMS_KEPT):
        path = tmp_path / ("bike%d.yaml" % i)
        path.write_text(text + "\n# %d\n" % i)
        load_params(str(path))
        assert len(params_module._KEPT) <= PARAMS_KEPT
