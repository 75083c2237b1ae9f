"""The benchmark scripts (``benchmarks/NAME.py``) as modules, loaded by path: for the tests, and for the
benchmarks that use one another's functions (PC only; the scripts are in the checkout, not the package).

Not through ``sys.path``: ``benchmarks/`` holds a ``control.py`` that, found there, would hide python-control
from every later ``import control`` (the design code's and the tests'). Each script is loaded once, as
``ev3bike_benchmark_NAME``, so a test and a benchmark that load the same script share one module.
"""
import importlib.util
import os
import sys

#: the prefix :func:`load` names its modules with (``ev3bike_benchmark_control``: never ``control``)
LOADED_AS = "ev3bike_benchmark_"
BENCHMARKS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks")


def load(name):
    """The module of ``benchmarks/<name>.py``."""
    key = LOADED_AS + name
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, os.path.join(BENCHMARKS, name + ".py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]
