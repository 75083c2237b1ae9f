"""``ev3bike model``: the matrices with their units, the weave and capsize speeds, the eigenvalue plot."""
import os

from ev3bike.cli import main
from ev3bike.physics import load_params
from ev3bike.physics.eigen import self_stable_speeds


def test_the_benchmark_bicycle_is_self_stable_where_meijaard_says(tmp_path, capsys):
    # Meijaard et al. (2007) Table 2: weave speed 4.292383 m/s, capsize speed 6.024262 m/s
    weave, capsize = self_stable_speeds(load_params("benchmark"))
    assert abs(weave - 4.292383) < 1e-5 and abs(capsize - 6.024262) < 1e-5
    png = str(tmp_path / "eig.png")
    assert main(["model", "benchmark", "--speed", "5", "--plot", png]) == 0
    out = capsys.readouterr().out
    assert "weave speed 4.292 m/s, capsize speed 6.024 m/s" in out and "self-stable between 4.292 and 6.024" in out
    assert "[kg m^2]" in out and "eigenvalues of A (1/s)" in out and "(rad, rad/s)" in out
    assert os.path.getsize(png) > 10000 and open(png, "rb").read(4) == b"\x89PNG"


def test_the_lego_bike_is_never_self_stable(capsys):
    assert main(["model", "lego"]) == 0
    out = capsys.readouterr().out
    assert "2 unstable" in out and "self-stable" not in out
    assert "steer duty fraction u (-1..1)" in out and "rad/s^2 per unit duty" in out
