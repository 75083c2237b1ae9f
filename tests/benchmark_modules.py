"""The benchmark scripts the tests check (``benchmarks/NAME.py``): ``load(name)`` is
:func:`ev3bike.testing.benchmark_scripts.load` (by path, never through ``sys.path``: ``benchmarks/``
holds a ``control.py`` that would hide python-control from every other test)."""
from ev3bike.testing.benchmark_scripts import load  # noqa: F401  (the tests import it from here)
