"""Frozen records: dataclasses whose methods are written once, not compiled for each class at import.

``@dataclass(frozen=True)`` writes a class's ``__init__``, ``__repr__``, ``__eq__``, ``__hash__``,
``__setattr__`` and ``__delattr__`` out as source and compiles each when its module is imported,
most of what importing the physics cost a process's first simulated ride (docs/sim.md, "Where a
process's first ride goes"): a 13-float class costs 10-15x what :func:`frozen` makes it in
(``python benchmarks/frozen_records.py``: 2.9-3.6 ms against 0.20-0.36 ms at load 4.4; the
milliseconds move with the load, the ratio less). :func:`frozen` keeps dataclasses' own fields, so
``dataclasses.fields``, ``replace``, ``asdict`` and ``is_dataclass`` work as on any dataclass, and
takes those six methods from :class:`Frozen`, which reads the same fields: the same behaviour as
``frozen=True`` (positional and keyword arguments, defaults and default factories, the same
``TypeError`` for a missing, unknown or repeated argument, ``FrozenInstanceError`` on assignment,
equality and hash over the fields that compare, ``repr`` over those that show); what
``frozen=True`` honours and :class:`Frozen` does not is refused by :func:`frozen`, one line.
"""
import dataclasses

#: class -> its fields in order (dataclasses.fields' tuple), the compared ones' names, the shown ones'
_plans = {}


def _plan(cls):
    plan = _plans.get(cls)
    if plan is None:
        fields = dataclasses.fields(cls)
        plan = _plans[cls] = (fields, tuple(f.name for f in fields if f.compare),
                              tuple(f.name for f in fields if f.repr))
    return plan


class Frozen(object):
    """The methods of a frozen dataclass, for :func:`frozen`'s classes (the module docstring)."""

    __slots__ = ()

    def __init__(self, *args, **kwargs):
        fields = _plan(type(self))[0]
        name = type(self).__qualname__
        if len(args) > len(fields):
            raise TypeError("%s.__init__() takes %d positional arguments but %d were given"
                            % (name, len(fields) + 1, len(args) + 1))
        for f, value in zip(fields, args):
            if f.name in kwargs:
                raise TypeError("%s.__init__() got multiple values for argument %r" % (name, f.name))
            object.__setattr__(self, f.name, value)
        missing = []
        for f in fields[len(args):]:
            if f.name in kwargs:
                value = kwargs.pop(f.name)
            elif f.default is not dataclasses.MISSING:
                value = f.default
            elif f.default_factory is not dataclasses.MISSING:
                value = f.default_factory()
            else:
                missing.append(f.name)
                continue
            object.__setattr__(self, f.name, value)
        if kwargs:                                   # what is left names no field
            raise TypeError("%s.__init__() got an unexpected keyword argument %r" % (name, next(iter(kwargs))))
        if missing:
            raise TypeError("%s.__init__() missing %d required argument%s: %s"
                            % (name, len(missing), "" if len(missing) == 1 else "s", ", ".join(map(repr, missing))))

    def __setattr__(self, name, value):
        raise dataclasses.FrozenInstanceError("cannot assign to field %r" % (name,))

    def __delattr__(self, name):
        raise dataclasses.FrozenInstanceError("cannot delete field %r" % (name,))

    def __repr__(self):
        shown = _plan(type(self))[2]
        return "%s(%s)" % (type(self).__qualname__, ", ".join("%s=%r" % (n, getattr(self, n)) for n in shown))

    def _compared(self):
        return tuple(getattr(self, n) for n in _plan(type(self))[1])

    def __eq__(self, other):
        if other.__class__ is self.__class__:
            return self._compared() == other._compared()
        return NotImplemented

    def __hash__(self):
        return hash(self._compared())


def frozen(cls):
    """``@dataclass(frozen=True)`` for a subclass of :class:`Frozen`: its fields, :class:`Frozen`'s methods.

    :class:`TypeError` (one line naming the class and the feature) for what ``frozen=True`` would honour and
    :class:`Frozen` does not: a ``__post_init__`` (never called), a field with ``init=False`` (taken as an
    argument), ``hash=`` (hashed as it compares), ``kw_only`` (taken positionally) or an ``InitVar`` (not
    an argument at all: not among ``dataclasses.fields``, which Frozen's ``__init__`` takes)."""
    if not issubclass(cls, Frozen):
        raise TypeError("%s must derive from Frozen" % cls.__qualname__)
    cls = dataclasses.dataclass(init=False, repr=False, eq=False)(cls)
    if hasattr(cls, "__post_init__"):
        raise TypeError("%s: a __post_init__, which Frozen's __init__ does not call (use @dataclass(frozen=True))"
                        % cls.__qualname__)
    for f in cls.__dataclass_fields__.values():        # with the InitVars (and ClassVars) fields() leaves out
        if f._field_type is dataclasses._FIELD_CLASSVAR:
            continue                                    # a class attribute: frozen=True takes it as Frozen does
        initvar = f._field_type is dataclasses._FIELD_INITVAR
        if initvar or not f.init or f.hash is not None or getattr(f, "kw_only", False) is True:
            what = ("an InitVar" if initvar else "init=False" if not f.init else
                    "hash=%r" % f.hash if f.hash is not None else "kw_only")
            raise TypeError("%s.%s: %s, which Frozen does not implement (use @dataclass(frozen=True))"
                            % (cls.__qualname__, f.name, what))
    return cls
