"""Shared test fixtures: where the thesis's reference files are."""
import json
import os

# Small (4x4) matrix work is many times slower with OpenBLAS threads fighting over
# two cores; one thread per process (subprocesses inherit it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Octave's output of the thesis script, copied from the seed material (tests/data/thesis/README.md).
SEED = os.path.join(REPO, "tests", "data", "thesis")


def reference(speed_tag=""):
    """Octave's output of the thesis script (``shared/seed/appendix-a.m corrected [V]``)."""
    name = "reference-corrected%s.json" % (("-v" + speed_tag) if speed_tag else "")
    with open(os.path.join(SEED, name)) as handle:
        return json.load(handle)


REFERENCE_TAGS = ["", "0.3", "0.4", "0.6"]


@pytest.fixture(params=REFERENCE_TAGS, ids=["V=0.531", "V=0.3", "V=0.4", "V=0.6"])
def thesis_reference(request):
    return reference(request.param)
