"""The output rule (ev3bike/outputs.py, docs/outputs.md) on every command that writes.

Issue 14's data-loss cases, each run through the real command: ``lab add --out LOG``,
``lab add --out`` over an existing model / the gains file / its own ``--model``
through a symlink, ``view A --overlay B --out B``, ``design --out ride.csv``; and the
rule's other halves: ``--force``, a missing parent folder, atomic writes.
"""
import hashlib
import os
import sys

import pytest

from ev3bike.cli import main
from ev3bike.errors import UserError
from ev3bike.outputs import atomic_path, check_output, is_ride_log, write_text
from ev3bike.testing import rides as ridegen

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GAINS = os.path.join(REPO, "gains", "default.yaml")
sys.path.insert(0, os.path.join(REPO, "tests", "view"))
from view_ridegen import write_ride  # noqa: E402  (the replay tests' synthetic log writer)


def digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


@pytest.fixture(scope="module")
def ride(tmp_path_factory):
    """A short simulated ride's log (free riding long enough for ``lab add`` to fit an effect)."""
    d = tmp_path_factory.mktemp("ride")
    return ridegen.runtime_ride(str(d), (), seed=3, duration_s=25.0)


@pytest.fixture
def log_copy(ride, tmp_path):
    path = str(tmp_path / "ride.csv")
    with open(ride, "rb") as src, open(path, "wb") as dst:
        dst.write(src.read())
    return path


def one_line_error(capsys, *words):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err
    return err


# -- the rule itself ----------------------------------------------------------
def test_a_ride_log_is_recognised_by_its_first_line(log_copy, tmp_path):
    assert is_ride_log(log_copy)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + open(log_copy, "rb").read())
    assert is_ride_log(str(bom))
    other = tmp_path / "x.csv"
    other.write_text("tick,t_us\n")
    assert not is_ride_log(str(other))


def test_inputs_through_links_and_logs_are_refused_even_with_force(log_copy, tmp_path):
    link = tmp_path / "link.csv"
    os.symlink(log_copy, str(link))
    hard = tmp_path / "hard.csv"
    os.link(log_copy, str(hard))
    for out in (log_copy, str(link), str(hard), os.path.join(str(tmp_path), ".", "ride.csv")):
        with pytest.raises(UserError, match="one of this command's inputs"):
            check_output(out, inputs=[log_copy], force=True)
    with pytest.raises(UserError, match="is a ride log"):
        check_output(str(hard), inputs=[], force=True)


def test_an_existing_output_needs_force(tmp_path):
    out = tmp_path / "m.yaml"
    out.write_text("keep me\n")
    with pytest.raises(UserError, match="exists; give --force"):
        check_output(str(out))
    assert check_output(str(out), force=True) == str(out)
    assert check_output(str(tmp_path / "new.yaml")) == str(tmp_path / "new.yaml")


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / "sub" / "dir" / "f.txt"
    write_text(str(out), "first\n")             # parents made
    assert out.read_text() == "first\n"
    with pytest.raises(RuntimeError):
        with atomic_path(str(out)) as tmp:
            with open(tmp, "w") as f:
                f.write("half")
            raise RuntimeError("crash mid-write")
    assert out.read_text() == "first\n"
    assert os.listdir(str(out.parent)) == ["f.txt"]


# -- the commands ---------------------------------------------------------------
def test_lab_add_never_writes_over_its_log(log_copy, capsys):
    before = digest(log_copy)
    for extra in ([], ["--force"]):
        assert main(["lab", "add", log_copy, "--effect", "gain", "--out", log_copy] + extra) == 2
        one_line_error(capsys, "--out", "inputs")
    assert digest(log_copy) == before


def test_lab_add_refuses_another_ride_log_the_gains_file_and_its_model_through_a_symlink(
        ride, log_copy, tmp_path, capsys):
    before = digest(log_copy)
    assert main(["lab", "add", ride, "--effect", "gain", "--out", log_copy, "--force"]) == 2
    one_line_error(capsys, "is a ride log")
    assert digest(log_copy) == before

    gains = tmp_path / "g.yaml"
    gains.write_bytes(open(GAINS, "rb").read())
    assert main(["lab", "add", ride, "--effect", "gain", "--out", str(gains)]) == 2
    one_line_error(capsys, "exists; give --force")
    assert digest(str(gains)) == digest(GAINS)

    model = tmp_path / "model.yaml"
    model.write_text("format: ev3bike-model/1\nparams: lego\neffects: []\n")
    link = tmp_path / "same.yaml"
    os.symlink(str(model), str(link))
    kept = digest(str(model))
    assert main(["lab", "add", ride, "--effect", "gain", "--model", str(model), "--out", str(link),
                 "--force"]) == 2
    one_line_error(capsys, "inputs")
    assert digest(str(model)) == kept


def test_lab_add_makes_the_parent_folder_and_refuses_to_replace_without_force(ride, tmp_path, capsys):
    out = tmp_path / "models" / "x.yaml"
    assert main(["lab", "add", ride, "--effect", "gain", "--out", str(out)]) == 0
    first = out.read_text()
    assert "ev3bike-model/1" in first
    capsys.readouterr()
    assert main(["lab", "add", ride, "--effect", "gain", "--out", str(out)]) == 2
    one_line_error(capsys, "exists; give --force")
    assert main(["lab", "add", ride, "--effect", "gain", "--out", str(out), "--force"]) == 0
    assert os.listdir(str(out.parent)) == ["x.yaml"]        # no temporary left behind


def test_view_never_writes_over_its_overlay(tmp_path, capsys):
    a = write_ride(tmp_path / "a", duration_s=3.0)
    b = write_ride(tmp_path / "b", duration_s=3.0, seed=2)
    before = digest(b)
    assert main(["view", a, "--overlay", b, "--out", b, "--force"]) == 2
    one_line_error(capsys, "--out", "inputs")
    assert digest(b) == before
    out = str(tmp_path / "new" / "replay.html")
    assert main(["view", a, "--out", out]) == 0
    assert main(["view", a, "--out", out]) == 0          # its own replay page is regenerated
    capsys.readouterr()
    page = tmp_path / "mine.html"
    page.write_text("<html>my notes</html>")
    assert main(["view", a, "--out", str(page)]) == 2     # any other file is not
    one_line_error(capsys, "exists; give --force")
    assert page.read_text() == "<html>my notes</html>"
    assert main(["view", a, "--out", str(page), "--force"]) == 0


def test_design_never_writes_over_a_log_but_regenerates_a_gains_file(log_copy, tmp_path, capsys):
    before = digest(log_copy)
    assert main(["design", "lego", "--speed", "0.531", "--out", log_copy, "--force"]) == 2
    one_line_error(capsys, "is a ride log")
    assert digest(log_copy) == before

    gains = str(tmp_path / "gains" / "mine.yaml")
    assert main(["design", "lego", "--speed", "0.531", "--out", gains]) == 0
    assert main(["design", "lego", "--speed", "0.531", "--out", gains]) == 0     # the regenerate line
    capsys.readouterr()
    notes = tmp_path / "notes.txt"
    notes.write_text("mine\n")
    assert main(["design", "lego", "--speed", "0.531", "--out", str(notes)]) == 2
    one_line_error(capsys, "exists; give --force")
    assert notes.read_text() == "mine\n"
    params = os.path.join(REPO, "ev3bike", "physics", "data", "lego.yaml")
    assert main(["design", params, "--speed", "0.531", "--out", str(tmp_path / "g.yaml"),
                 "--plot", params, "--force"]) == 2
    one_line_error(capsys, "--plot", "inputs")


@pytest.mark.slow
def test_compare_and_report_plots_follow_the_rule(ride, tmp_path, capsys):
    plots = str(tmp_path / "plots")
    assert main(["lab", "compare", ride, "--plots", plots]) == 0
    names = sorted(os.listdir(plots))
    assert len(names) == 3
    assert main(["lab", "compare", ride, "--plots", plots]) == 0          # plots are regenerated
    capsys.readouterr()
    mine = os.path.join(plots, names[0])
    with open(mine, "w") as f:
        f.write("not a plot: someone's notes under that name\n")
    assert main(["lab", "compare", ride, "--plots", plots]) == 2
    one_line_error(capsys, "--plots", "exists; give --force")
    assert open(mine).read().startswith("not a plot")
    assert main(["lab", "compare", ride, "--plots", plots, "--force"]) == 0
    capsys.readouterr()

    rep = str(tmp_path / "a" / "rep")
    assert main(["lab", "report", ride, "--model", "lego", "--out", rep, "--no-diagnose"]) == 0
    assert main(["lab", "report", ride, "--model", "lego", "--out", rep, "--no-diagnose"]) == 0
    capsys.readouterr()
    page = os.path.join(rep, "report.html")
    with open(page, "w") as f:
        f.write("my own notes\n")
    assert main(["lab", "report", ride, "--model", "lego", "--out", rep, "--no-diagnose"]) == 2
    one_line_error(capsys, "exists; give --force")
    assert open(page).read() == "my own notes\n"
    assert main(["lab", "report", ride, "--model", "lego", "--out", ride]) == 2
    one_line_error(capsys, "inputs")


def test_model_plot_follows_the_rule(log_copy, tmp_path, capsys):
    params = os.path.join(REPO, "ev3bike", "physics", "data", "lego.yaml")
    assert main(["model", params, "--plot", params, "--force"]) == 2
    one_line_error(capsys, "--plot", "inputs")
    assert main(["model", "lego", "--plot", log_copy, "--force"]) == 2
    one_line_error(capsys, "is a ride log")
    png = str(tmp_path / "plots" / "eig.png")
    assert main(["model", "lego", "--plot", png]) == 0
    assert main(["model", "lego", "--plot", png]) == 0          # a plot is regenerated
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_a_plots_folder_that_cannot_be_made_is_one_line(ride, capsys):
    assert main(["lab", "compare", ride, "--plots", "/proc/nope"]) == 2      # was FileNotFoundError
    one_line_error(capsys, "--plots /proc/nope", "cannot make the directory")
