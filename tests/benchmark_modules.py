"""The benchmark scripts the tests check (``benchmarks/NAME.py``): ``load(name)`` is
:func:`ev3bike.testing.benchmark_scripts.load` (by path, never through ``sys.path``: ``benchmarks/``
holds a ``control.py`` that would hide python-control from every other test).

:func:`strays` names what breaks that rule in a process; ``conftest.py`` asks it after every test, so the
test that breaks it fails (``tests/test_benchmark_loading.py`` checks the check): a module loaded by name
fails that test only, ``benchmarks/`` left on ``sys.path`` that test and every one after it.
"""
import os

from ev3bike.testing.benchmark_scripts import BENCHMARKS, LOADED_AS, load  # noqa: F401  (the tests import load from here)


def strays(modules, path, seen=()):
    """What makes ``import NAME`` find a benchmark script: ``benchmarks/`` on ``path`` (``sys.path``), and
    each module of ``modules`` (``sys.modules``, the names not in ``seen``) loaded from a file under
    ``benchmarks/`` by another name than :func:`load` gives it (``import control`` with ``benchmarks/`` on
    ``sys.path`` once, CI's failure of 2026-12-21)."""
    found = ["benchmarks/ on sys.path (%s)" % entry for entry in path
             if entry and os.path.abspath(entry) == BENCHMARKS]
    for name in sorted(set(modules) - set(seen)):
        where = getattr(modules[name], "__file__", None) or ""
        if not name.startswith(LOADED_AS) and os.path.abspath(where).startswith(BENCHMARKS + os.sep):
            found.append("module %r is %s, imported by name: use benchmark_modules.load" % (name, where))
    return found
