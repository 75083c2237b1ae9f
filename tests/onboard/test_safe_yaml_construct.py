"""The bounded YAML reader's one-walk constructor (``safe_yaml._construct``) makes what PyYAML's
SafeConstructor (``construct_document``) makes of the same measured nodes: the same types, the same
floats to the bit, the same dict orders, the same objects shared where a node is met again (an
alias); and whatever it leaves to PyYAML (merge keys, explicit tags, odd floats) is PyYAML's.

The texts: the shipped files, seeded mutations of them (the fuzz test's own), random token sequences,
and the cases the walk must hand over. Both composers' nodes (libyaml's where it is, the pure loader's).
"""
import math
import os
import random
import struct

import pytest

from ev3bike.errors import ConfigError
from ev3bike.onboard import safe_yaml
from ev3bike.testing.fuzz import mutate_text

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FILES = ["gains/default.yaml", "gains/thesis.yaml", "gains/delay.yaml", "ev3bike/physics/data/lego.yaml",
         "ev3bike/physics/data/benchmark.yaml"]
MUTATIONS = 40
TOKENS = ["a", "1", "1_0", "-1e3", "1.5", "-0.0", "+2.", ".inf", ".NaN", "1:30.5", "2026-12-20", "~", "yes", "x y",
          ": ", "- ", ", ", "[", "]", "{", "}", "&a ", "*a", "&b ", "*b", "? ", "<<: ", "=: ", "'1.5'", "\n", "\n  ",
          "\n    ", " ", "# c"]


def read(name):
    with open(os.path.join(REPO, name), "rb") as f:
        return f.read()


def nodes(text):
    """The measured root nodes of ``text`` by each composer that takes it (``[]``: a text refused)."""
    out = []
    fast = safe_yaml._compose_fast(text)
    if fast is not None:
        out.append(fast)
    loader = None
    try:
        loader = safe_yaml._BoundedLoader(text)     # its reader refuses control characters here
        node = loader.get_single_node()
        if node is not None:
            safe_yaml._measure(node, [], 0, {}, set())
            out.append(node)
    except Exception:                   # noqa: a text the reader refuses has no values to compare
        pass
    finally:
        if loader is not None:
            loader.dispose()
    return out


def form(value, seen):
    """``value`` as nested tuples of types and exact contents (a float by its bits), an object met
    again named by the order it was first met: two values of one form are the same to the bit and share alike."""
    if id(value) in seen:
        return ("again", seen[id(value)])
    if isinstance(value, (list, dict, float, str)):
        seen[id(value)] = len(seen)
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    if isinstance(value, list):
        return ("list", tuple(form(v, seen) for v in value))
    if isinstance(value, dict):
        return ("dict", tuple((form(k, seen), form(v, seen)) for k, v in value.items()))
    return (type(value).__name__, repr(value))


def pyyaml(node):
    """What PyYAML's SafeConstructor makes of ``node``: its value, or its error's type."""
    loader = safe_yaml._BoundedLoader("")
    try:
        return "value", form(loader.construct_document(node), {})
    except Exception as exc:            # noqa: compared, not judged
        return "error", type(exc).__name__
    finally:
        loader.dispose()


def ours(node):
    loader = safe_yaml._BoundedLoader("")
    try:
        return "value", form(safe_yaml._values(node, loader), {})
    except Exception as exc:            # noqa: compared, not judged
        return "error", type(exc).__name__
    finally:
        loader.dispose()


def same(text):
    """Compare the two on each composer's nodes, composed anew for each (PyYAML's constructor edits a
    merge key's nodes); the number of composers compared."""
    compared = 0
    for mine, theirs in zip(nodes(text), nodes(text)):
        assert ours(mine) == pyyaml(theirs), repr(text[:300])
        compared += 1
    return compared


@pytest.mark.parametrize("name", FILES)
def test_the_shipped_files_are_walked_to_pyyamls_values(name, monkeypatch):
    text = read(name).decode("utf-8")
    assert same(text) == (2 if safe_yaml._BoundedCLoader is not None else 1)   # both composers where libyaml is
    # the walk takes the whole file: PyYAML's constructor is not asked (a walk that handed over would fail here)
    def refuse(self, node):
        raise AssertionError("construct_document called")
    monkeypatch.setattr(safe_yaml._BoundedLoader, "construct_document", refuse)
    safe_yaml.clear_cache()
    assert safe_yaml.load_yaml(text, name)["format"].startswith("ev3bike-")


@pytest.mark.parametrize("name", FILES)
def test_seeded_mutations_are_walked_to_pyyamls_values(name):
    raw = read(name)
    rng = random.Random("safe_yaml_construct:" + name)
    compared = 0
    for _ in range(MUTATIONS):
        compared += same(mutate_text(raw, rng).decode("utf-8", "replace"))
    assert compared > MUTATIONS // 2


def test_random_token_sequences_are_walked_to_pyyamls_values():
    rng = random.Random("safe_yaml_construct:tokens")
    compared = 0
    for _ in range(3000):
        compared += same("".join(rng.choice(TOKENS) for _ in range(rng.randrange(1, 25))))
    assert compared > 1000


@pytest.mark.parametrize("text", [
    "a: &x [1.5, 2]\nb: *x\nc: [*x, *x]\n",                     # a list met again: the same list
    "a: &x 1.5\nb: *x\nc: &y text\nd: *y\n",                     # a scalar met again: the same object
    "base: &b {x: 1, y: [1, 2]}\nderived:\n  <<: *b\n  y: 3\n",   # a merge key: PyYAML's
    "a: {=: 1, b: 2}\n",                                          # a value key: PyYAML's
    "- 1_000.5\n- .inf\n- -.inf\n- .NaN\n- 1:30.5\n- -1:30.5\n- 1e3\n- -1E-3\n- -0.0\n- +1.5\n- 1.\n- 6.02e+23\n",
    "- 0\n- -7\n- 0x1f\n- 0o17\n- 017\n- 0b101\n- 1_000\n- 1:30\n- +3\n",
    "- ~\n- null\n- yes\n- Off\n- 2026-12-20\n- 2026-12-20 10:00:00+01:00\n- '1.5'\n- \"x\"\n",
    "? [1, 2]\n: x\n",                                            # an unhashable key: PyYAML's error
    "{1: a, 1.0: b, true: c}\n",                                  # keys that compare equal: PyYAML's dict
    "a: !!float 1\nb: !!str 1.5\nc: !!int '7'\nd: !!float ' 2.5'\n",  # explicit tags (the pure loader's)
    "a: !!set {x, y}\n", "a: !!omap [{x: 1}]\n", "a: !!pairs [{x: 1}]\n", "a: !!binary aGk=\n",   # one each:
    "a: !!seq [1]\nb: !!map {x: 1}\n", "!!set {x, y}\n",                   # a hand-over is the whole document's
    "a: !!float x\nb: 1\n", "a: !!int 1.5\n", "a: !!bool maybe\n", "a: !!timestamp 2026-13-45\n",
])
def test_what_the_walk_hands_over_or_shares_is_pyyamls(text):
    assert same(text) >= 1


def test_a_float_of_decimals_is_floats_own_reading_of_its_text():
    """The walk's one rule of its own: a float's text of ``0-9 . e E + -`` is ``float(text)``, which is
    PyYAML's ``sign * float(rest)`` (moving the sign is exact), -0.0 and overflows included."""
    rng = random.Random("decimals")
    texts = ["-0.0", "+0.0", "0.", "-1e999", "1e-400", "-2.5e-324", "9" * 30 + ".5"]
    for _ in range(2000):
        x = rng.uniform(-1, 1) * 10.0 ** rng.randint(-320, 308)
        texts += [repr(x), "%.3e" % x, "%+.17g" % x]
    for text in texts:
        node = safe_yaml.yaml.ScalarNode(safe_yaml._FLOAT_TAG, text)
        ours_ = safe_yaml._construct(node, safe_yaml._BoundedLoader(""), {})
        theirs = safe_yaml._BoundedLoader("").construct_object(node)
        assert struct.pack("<d", ours_) == struct.pack("<d", theirs) or (math.isnan(ours_) and math.isnan(theirs)), text


def test_refusals_are_unchanged():
    for text, message in [("a: !!float x\n", "unreadable value"), ("a: !!bool maybe\n", "is not a !!bool"),
                          ("? [1, 2]\n: x\n", "not valid YAML")]:
        safe_yaml.clear_cache()
        with pytest.raises(ConfigError, match=message):
            safe_yaml.load_yaml(text, "f.yaml")
