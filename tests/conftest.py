"""Shared test fixtures: the thesis's reference numbers at each speed."""
import os

# Small (4x4) matrix work is many times slower with OpenBLAS threads fighting over
# two cores; one thread per process (subprocesses inherit it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

from thesis_reference import reference

REFERENCE_SPEEDS = [0.531, 0.3, 0.4, 0.6]


@pytest.fixture(params=REFERENCE_SPEEDS, ids=["V=%g" % v for v in REFERENCE_SPEEDS])
def thesis_reference(request):
    return reference(request.param)
