"""``ev3bike lab report``: one self-contained HTML page, opened in headless Chromium as a user would.

The ride hides a dead zone of 0.08 (the runtime on the simulated bike); the two
models are the nominal one and a model file with the dead zone. The page must
say in its headline how much the dead zone cut the held-out error, draw both
models' predictions beside the measured readings, and not be blank.
"""
import re

import numpy as np
import pytest

from ev3bike.cli import main
from ev3bike.lab.report import COLOURS, change_words, headline, model_labels
from ev3bike.physics.model import load_model, nominal_model
from ev3bike.testing import rides as ridegen
from ev3bike.testing.browser import BROWSER, chromium

DZ_MODEL = "format: ev3bike-model/1\nparams: lego\neffects:\n- {name: deadzone, width: 0.08}\n"

pytestmark = pytest.mark.slow       # a whole ride and its lab work per module


@pytest.fixture(scope="module")
def page(ride_dir, tmp_path_factory):
    log = ridegen.runtime_ride(ride_dir, ("deadzone:width=0.08",), seed=21, duration_s=25.0, amplitude=0.1)
    d = tmp_path_factory.mktemp("report")
    model = d / "dz.yaml"
    model.write_text(DZ_MODEL)
    out = d / "page.html"
    assert main(["lab", "report", log, "--model", "lego", "--model", str(model), "--out", str(out),
                 "--effect", "deadzone", "--effect", "gain"]) == 0
    return out


def test_the_page_stands_alone(page):
    text = page.read_text()
    # no network, no other file: every figure inlined, nothing fetched
    assert not re.search(r"""(src|href)=["'](?!data:)""", text)
    assert "http://" not in text and "https://" not in text
    m = re.search(r'<p class="headline">adding deadzone cut the held-out 10-step error by (\d+) %', text)
    assert m, "no headline"
    assert int(m.group(1)) >= 50          # the dead zone is the effect hidden in the ride
    # the diagnosis of the nominal model names the dead zone; of the last one, nothing
    assert "missing effect: deadzone" in text and "no significant missing effect" in text


@pytest.mark.skipif(BROWSER is None, reason="no chromium on PATH (apt-get install chromium)")
def test_the_page_in_a_browser(page, tmp_path):
    PIL = pytest.importorskip("PIL.Image")
    dom = chromium(tmp_path, "--dump-dom", "file://%s" % page).stdout
    assert re.search(r'class="headline">adding deadzone cut the held-out 10-step error by \d+ %', dom)
    png = tmp_path / "report.png"
    chromium(tmp_path, "--screenshot=%s" % png, "file://%s" % page, height=3000)
    img = np.asarray(PIL.open(str(png)).convert("RGB")).astype(int)
    # not blank: most of a report is white paper, but a good part is ink
    ink = (img.sum(axis=2) < 600)
    assert 0.03 < ink.mean() < 0.6
    # both models' curves are drawn, each in its colour (the table's swatches are 2 x ~170 pixels)
    for colour in COLOURS[:2]:
        rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
        near = (np.abs(img - rgb).max(axis=2) < 40).sum()
        assert near > 3000, (colour, near)


def test_models_are_never_named_alike():
    a, b = nominal_model("lego"), nominal_model("benchmark")
    assert a.name == b.name == "nominal"
    assert model_labels([a, b], ["lego", "benchmark"]) == ["nominal (lego)", "nominal (benchmark)"]
    assert len(set(model_labels([a, a], ["lego", "lego"]))) == 2
    assert len(set(model_labels([a, a]))) == 2


def test_the_headline_says_what_changed(tmp_path):
    f = tmp_path / "dz.yaml"
    f.write_text(DZ_MODEL)
    dz = load_model(str(f))
    assert change_words(nominal_model("lego"), dz) == "adding deadzone"
    assert change_words(dz, nominal_model("lego")) == "removing deadzone"
    assert headline("a", "b", "adding deadzone", 0.15) == \
        "adding deadzone cut the held-out 10-step error by 85 % (b vs a)"
    assert "raised the held-out 10-step error by 20 %" in headline("a", "b", "adding lag", 1.2)
