"""The lab from Python, as in a notebook: results print their summary, plots are figures, docstrings everywhere."""
import inspect

import pytest

import ev3bike.lab as lab
from ev3bike.testing import rides as ridegen


@pytest.fixture(scope="module")
def log(ride_dir):
    return lab.read_log(ridegen.runtime_ride(ride_dir, ("deadzone:width=0.08",), seed=21, duration_s=25.0,
                                             amplitude=0.1))


def test_results_show_their_summary_and_figures(log, tmp_path):
    from matplotlib.figure import Figure
    c = lab.compare(log, lab.load_model("lego"))
    assert repr(c) == c.summary() and "Ljung-Box" in repr(c)
    figs = c.figures()
    assert len(figs) == 3 and all(isinstance(f, Figure) for f in figs)
    assert all(len(f.axes) >= 2 and f.axes[0].lines or f.axes[0].patches for f in figs)
    paths = c.plot(str(tmp_path / "plots"))            # files when asked
    assert [open(p, "rb").read(4) for p in paths] == [b"\x89PNG"] * 3
    d = lab.diagnose(log, lab.load_model("lego"), effects=["deadzone", "gain"])
    assert repr(d) == d.summary() and "verdict: missing effect: deadzone" in repr(d)
    r = lab.report(log, [lab.load_model("lego")], str(tmp_path / "r.html"), diagnose_models=None)
    assert r._repr_html_().startswith("<!DOCTYPE html>")
    assert "thesis tables 2.1/2.2" in repr(lab.thesis_check())


def test_every_public_name_of_the_lab_has_a_docstring():
    silent = []
    for name in lab.__all__:
        obj = getattr(lab, name)
        if not inspect.getdoc(obj):
            silent.append(name)
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and inspect.isfunction(member) and not inspect.getdoc(member):
                    silent.append("%s.%s" % (name, attr))
    assert not silent, "no docstring: %s" % ", ".join(silent)
