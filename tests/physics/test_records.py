"""ev3bike.physics.records.frozen against the reference it stands in for, ``@dataclass(frozen=True)``
(the standard library's): the same class body both ways, the same behaviour."""
import dataclasses
from typing import Optional, Tuple

import pytest

from ev3bike.physics.records import Frozen, frozen


def _body(base):
    class Record(base):
        name: str
        mass: float
        dims: Tuple[float, ...] = ()
        axis: Optional[str] = None
        source: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

        @property
        def heavy(self):
            return self.mass > 1.0
    return Record


Ours = frozen(_body(Frozen))
Reference = dataclasses.dataclass(frozen=True)(_body(object))


def _outcome(cls, args, kwargs):
    try:
        r = cls(*args, **kwargs)
    except TypeError:
        return "TypeError"
    return tuple((f.name, getattr(r, f.name)) for f in dataclasses.fields(r)), r.heavy


@pytest.mark.parametrize("args, kwargs", [
    (("a", 2.0), {}), (("a",), {"mass": 0.5, "axis": "z"}), ((), {"name": "b", "mass": 1.0, "dims": (1.0, 2.0)}),
    (("a", 2.0, (1.0,), "x", {"k": 1}), {}),
    (("a",), {}), (("a", 1.0, (), None, {}, 6), {}), (("a",), {"name": "b", "mass": 1.0}),
    (("a", 1.0), {"colour": "red"}), ((), {}),
])
def test_construction_as_a_frozen_dataclass(args, kwargs):
    assert _outcome(Ours, args, kwargs) == _outcome(Reference, args, kwargs)


def test_fields_equality_hash_repr_frozen_replace_asdict_as_a_frozen_dataclass():
    a, b, c = Ours("a", 2.0, source={"x": 1}), Ours("a", 2.0, source={"y": 2}), Ours("a", 3.0)
    ra, rb, rc = Reference("a", 2.0, source={"x": 1}), Reference("a", 2.0, source={"y": 2}), Reference("a", 3.0)
    assert dataclasses.is_dataclass(a) and [f.name for f in dataclasses.fields(a)] == [f.name for f in dataclasses.fields(ra)]
    assert (a == b, a == c, a != c) == (ra == rb, ra == rc, ra != rc) == (True, False, True)   # source not compared
    assert (a == ra) is False and a.__eq__(ra) is NotImplemented
    assert hash(a) == hash(b) and hash(a) != hash(c)
    assert repr(a) == repr(ra) == "_body.<locals>.Record(name='a', mass=2.0, dims=(), axis=None)"
    for record in (a, ra):
        with pytest.raises(dataclasses.FrozenInstanceError):
            record.mass = 1.0
        with pytest.raises(dataclasses.FrozenInstanceError):
            del record.name
    assert dataclasses.replace(a, mass=5.0) == Ours("a", 5.0) and dataclasses.replace(a, mass=5.0).source == {"x": 1}
    assert dataclasses.asdict(a) == dataclasses.asdict(ra)
    with pytest.raises(TypeError):
        hash(Ours("a", 1.0, dims=[1.0]))                 # an unhashable field: no hash, as the reference
    with pytest.raises(TypeError):
        hash(Reference("a", 1.0, dims=[1.0]))


def test_only_a_frozen_record_class_is_taken():
    with pytest.raises(TypeError, match="must derive from Frozen"):
        frozen(_body(object))


@pytest.mark.parametrize("extra, words", [
    ({"__post_init__": lambda self: None}, "_Body: a __post_init__"),
    ({"note": dataclasses.field(default="", init=False)}, "_Body.note: init=False"),
    ({"note": dataclasses.field(default="", hash=False)}, "_Body.note: hash=False"),
    ({"note": dataclasses.field(default="", kw_only=True)}, "_Body.note: kw_only"),
    ({"__annotations__": {"name": str, "note": dataclasses.InitVar[str]}}, "_Body.note: an InitVar"),
])
def test_what_frozen_does_not_implement_is_refused_in_one_line_naming_the_class(extra, words):
    """Each is honoured by ``@dataclass(frozen=True)`` and would be silently wrong here: the hook never called,
    the field taken as an argument, hashed although it says not, taken positionally, or (an InitVar) refused
    as an argument."""
    namespace = {"__annotations__": {"name": str, "note": str}, "name": "x"}
    namespace.update(extra)
    if "note" not in extra:
        namespace["note"] = ""
    cls = type("_Body", (Frozen,), namespace)
    with pytest.raises(TypeError) as err:
        frozen(cls)
    assert str(err.value).startswith(words) and "\n" not in str(err.value)


def test_a_class_variable_is_a_class_attribute_as_frozen_true_has_it():
    """A ``ClassVar`` is no field: ``@dataclass(frozen=True)`` takes one written as ``field(init=False)``,
    and so does :func:`frozen` (its refusals look at the fields only)."""
    import typing
    namespace = {"__annotations__": {"name": str, "unit": typing.ClassVar[int]}, "name": "x",
                 "unit": dataclasses.field(default=3, init=False)}
    cls = frozen(type("_Body", (Frozen,), namespace))
    assert cls(name="y").name == "y" and [f.name for f in dataclasses.fields(cls)] == ["name"]
