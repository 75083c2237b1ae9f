"""Fixtures for the onboard runtime: gains documents and files."""
import copy

import pytest
import yaml

from onboard_helpers import DEFAULT_GAINS, reference_gains_document, write_gains


@pytest.fixture
def gains_doc():
    return copy.deepcopy(reference_gains_document())


@pytest.fixture
def default_doc():
    with open(DEFAULT_GAINS) as f:
        return yaml.safe_load(f)


@pytest.fixture
def gains_file(tmp_path, gains_doc):
    """Write a (possibly changed) gains document; returns a function doc -> path."""
    def make(doc=None, name="gains.yaml"):
        return write_gains(tmp_path / name, gains_doc if doc is None else doc)
    return make
