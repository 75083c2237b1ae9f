"""The Meijaard et al. (2007) benchmark bicycle, against the paper's published numbers."""
import numpy as np
import pytest

from ev3bike.physics import load_params, whipple_matrices
from ev3bike.physics.eigen import capsize_speed, eigenvalues, weave_speed

# Meijaard, Papadopoulos, Ruina, Schwab (2007), Proc. R. Soc. A 463, section 5, eq. (5.4)
PUBLISHED = {
    "M": [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]],
    "C1": [[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]],
    "K0": [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]],
    "K2": [[0.0, 76.59734589573222], [0.0, 2.65431523794604]],
}

# Table 2 of the same paper: eigenvalues at v = 0, 1, ..., 10 m/s, sorted by real part here.
TABLE_2 = {
    0: [-5.53094371765393, -3.13164324790656, 3.13164324790656, 5.53094371765393],
    1: [-7.11008014637442, -3.13423125066578, 3.52696170990070 - 0.80774027519930j, 3.52696170990070 + 0.80774027519930j],
    2: [-8.67387984831735, -3.07158645641514, 2.68234517512745 - 1.68066296590675j, 2.68234517512745 + 1.68066296590675j],
    3: [-10.35101467245920, -2.63366137253667, 1.70675605663975 - 2.31582447384325j, 1.70675605663975 + 2.31582447384325j],
    4: [-12.15861426576450, -1.42944427361326, 0.41325331521125 - 3.07910818603206j, 0.41325331521125 + 3.07910818603206j],
    5: [-14.07838969279820, -0.77534188219585 - 4.46486771378823j, -0.77534188219585 + 4.46486771378823j, -0.32286642900409],
    6: [-16.08537123098030, -1.52644486584142 - 5.87673060598709j, -1.52644486584142 + 5.87673060598709j, -0.00406690076970],
    7: [-18.15788466125262, -2.13875644258362 - 7.19525913329805j, -2.13875644258362 + 7.19525913329805j, 0.10268170574766],
    8: [-20.27940894394569, -2.69348683581097 - 8.46037971396931j, -2.69348683581097 + 8.46037971396931j, 0.14327879765713],
    9: [-22.43788559040858, -3.21675402252485 - 9.69377351531791j, -3.21675402252485 + 9.69377351531791j, 0.15790184030917],
    10: [-24.62459635017404, -3.72016840437287 - 10.90681139476287j, -3.72016840437287 + 10.90681139476287j, 0.16105338653172],
}


@pytest.fixture(scope="module")
def benchmark():
    return load_params("benchmark")


@pytest.mark.parametrize("name", ["M", "C1", "K0", "K2"])
def test_matrices_equal_the_published_ones(benchmark, name):
    got = getattr(whipple_matrices(benchmark), name)
    want = np.array(PUBLISHED[name])
    zero = want == 0
    assert np.all(np.abs(got[zero]) < 1e-14)
    np.testing.assert_allclose(got[~zero], want[~zero], rtol=1e-12, atol=0)


@pytest.mark.parametrize("speed", sorted(TABLE_2))
def test_eigenvalues_equal_table_2(benchmark, speed):
    got = eigenvalues(benchmark, [speed])[0]
    want = sorted(np.array(TABLE_2[speed], dtype=complex), key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


def test_weave_and_capsize_speeds(benchmark):
    # Meijaard et al. (2007), section 5: v_w = 4.2923825363 m/s, v_c = 6.0242620154 m/s
    assert weave_speed(benchmark, 3.0, 5.0) == pytest.approx(4.2923825363, abs=1e-9)
    assert capsize_speed(benchmark, 5.0, 7.0) == pytest.approx(6.0242620154, abs=1e-9)


def test_self_stable_between_weave_and_capsize(benchmark):
    inside = eigenvalues(benchmark, [5.0])[0]
    outside = eigenvalues(benchmark, [3.0, 7.0])
    assert np.all(inside.real < 0)
    assert np.all(np.any(outside.real > 0, axis=1))
