"""The bounded YAML reader keeps the nodes of the texts it read: a text read again gives the same
values as the first time, as new objects, and the same refusals."""
import os

import pytest

from ev3bike.errors import ConfigError
from ev3bike.onboard import safe_yaml

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def fresh(text):
    safe_yaml._NODES.clear()
    return safe_yaml.load_yaml(text, "f.yaml")


@pytest.mark.parametrize("name", ["gains/default.yaml", "ev3bike/physics/data/lego.yaml"])
def test_a_file_read_again_gives_the_same_values_as_new_objects(name):
    with open(os.path.join(REPO, name), "rb") as f:
        raw = f.read()
    first = fresh(raw)
    assert len(safe_yaml._NODES) == 1
    again = safe_yaml.load_yaml(raw, name)
    assert again == first and again is not first
    again["format"] = "changed"                    # the caller's to change: the next read is the file's
    assert safe_yaml.load_yaml(raw, name) == first


def test_merge_keys_and_aliases_read_the_same_twice():
    text = "base: &b {x: 1, y: [1, 2]}\nderived:\n  <<: *b\n  y: 3\nlist: [*b, *b]\n"
    first = fresh(text)
    assert first["derived"] == {"x": 1, "y": 3}
    assert safe_yaml.load_yaml(text, "f.yaml") == first == safe_yaml.load_yaml(text, "f.yaml")


@pytest.mark.parametrize("text", ["a: 1\na: 2\n", "a: [1, 2\n", "a: " + "[" * 50 + "]" * 50 + "\n",
                                  "a: !!timestamp 2026-13-45\n",
                                  # PyYAML's constructor edits a merge key's nodes before it refuses one: kept
                                  # nodes, the text read again was {'b': 1} (a text is kept once constructed)
                                  "<<: x\nb: 1\n", "a: {<<: [{x: 1}, 2]}\n"])
def test_a_refused_text_is_refused_every_time(text):
    safe_yaml._NODES.clear()
    messages = []
    for _ in range(2):
        with pytest.raises(ConfigError) as info:
            safe_yaml.load_yaml(text, "f.yaml")
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_only_the_last_few_texts_are_kept():
    safe_yaml._NODES.clear()
    for i in range(3 * safe_yaml.NODES_KEPT):
        safe_yaml.load_yaml("a: %d\n" % i, "f.yaml")
        assert len(safe_yaml._NODES) <= safe_yaml.NODES_KEPT
