"""A package's public names, imported on first use (PC).

``ev3bike`` registers every area's subcommands at start-up, which imports each area's package; a
package whose ``__init__`` imported its API eagerly made every command (``ev3bike watch --help``
too) pay for scipy (``ev3bike.lab`` cost ~3 s of start-up before this). A package lists its names
instead::

    __all__ = lazy_exports(__name__, {"compare": ".compare", "read_log": "ev3bike.logs"})

and ``from ev3bike.lab import compare`` imports ``ev3bike.lab.compare`` then (PEP 562's module
``__getattr__``, here as the package's class so that it can also guard the name below).

A public name spelt like one of the package's modules (``ev3bike.lab.compare`` defines
``compare``) stays the name: importing the module later (``from ev3bike.lab.compare import ...``)
would otherwise bind the module over it on the package, as the import system does for every
submodule, and ``from ev3bike.lab import compare`` would hand back a module where it handed the
function when the package imported its names eagerly.
"""
import importlib
import sys
import types


class LazyPackage(types.ModuleType):
    """The class a package's module takes in :func:`lazy_exports`; its table is ``_lazy_exports``."""

    def __getattr__(self, name):
        exports = self.__dict__.get("_lazy_exports", {})
        if name not in exports:
            raise AttributeError("module %r has no attribute %r" % (self.__name__, name))
        value = getattr(importlib.import_module(exports[name], self.__name__), name)
        self.__dict__[name] = value         # the next look-up is a plain attribute's
        return value

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and name in self.__dict__.get("_lazy_exports", {}):
            return      # a submodule of the public name's spelling, being imported: the name stays the name
        super().__setattr__(name, value)

    def __dir__(self):
        return sorted(set(self.__dict__) | set(self.__dict__.get("_lazy_exports", {})))


def lazy_exports(package, exports):
    """Make the names of ``exports`` ({name: module}) importable from ``package`` on first use.

    ``package`` is the package's ``__name__``; a module starting with ``.`` is relative to it
    (``".compare"``), others are absolute (``"ev3bike.logs"``). Returns the sorted names, the
    package's ``__all__``. A module named wrongly fails when its name is first used, as an import
    in the ``__init__`` would have at start-up: the tests that import every public name catch it.
    """
    module = sys.modules[package]
    module.__dict__["_lazy_exports"] = dict(exports)
    module.__class__ = LazyPackage
    return sorted(exports)
