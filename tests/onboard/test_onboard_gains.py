"""The gains loader: every key, type, shape and range checked, the key named in the error."""
import hashlib
import math

import pytest

from onboard_helpers import DEFAULT_GAINS, DELAY_GAINS
from ev3bike.errors import ConfigError
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.schedule import bracket


def test_the_shipped_default_file_loads_with_its_hash(default_doc):
    g = load_gains(DEFAULT_GAINS)
    with open(DEFAULT_GAINS, "rb") as f:
        assert g.sha256 == hashlib.sha256(f.read()).hexdigest()
    assert len(g.schedule) == len(default_doc["schedule"])
    # sorted by speed (a law scheduled on the measured latency too: by latency_s, then speed within each)
    order = [(getattr(e, "latency_s", 0.0), e.speed_mps) for e in g.schedule]
    assert order == sorted(order) and len(set(order)) == len(order)
    assert g.machine.slow_read_every == default_doc["machine"]["slow_read_every"]
    assert g.hardware["steer"]["port"] == default_doc["hardware"]["steer"]["port"]
    assert all(len(e.Ad) == 4 and len(e.L) == 4 and len(e.L[0]) == 2 for e in g.schedule)


def test_reference_document_loads_to_plain_lists(gains_file, gains_doc):
    g = load_gains(gains_file())
    e = g.schedule[0]
    assert e.K == pytest.approx(gains_doc["schedule"][0]["K"])
    assert isinstance(e.Ad[3][3], float) and isinstance(e.Bd, list) and len(e.Bd) == 4
    assert g.machine.time_limit_s == 10.0
    assert g.excitation == {"kind": "none"}


def _set(doc, path, value):
    node = doc
    for part in path[:-1]:
        node = node[part]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()

BAD = [
    # (path into the document, value, key named, words of the problem)
    (("schedule", 0, "L"), [[1, 2, 3, 4]] * 2, "schedule[0].L", "4x2"),
    (("schedule", 0, "Ad"), [[1, 2, 3]] * 4, "schedule[0].Ad[0]", "4x4 numbers (a row of 4)"),   # the row named
    (("schedule", 0, "K"), [1, 2, 3], "schedule[0].K", "4 numbers"),
    (("schedule", 0, "Bd"), "abc", "schedule[0].Bd", "4 numbers"),
    (("schedule", 0, "Ad", 1, 2), "x", "schedule[0].Ad[1][2]", "number"),
    (("schedule", 0, "L", 3, 1), float("nan"), "schedule[0].L[3][1]", "finite"),
    (("schedule", 0, "K", 0), True, "schedule[0].K[0]", "number"),
    (("schedule", 0, "speed_mps"), -0.1, "schedule[0].speed_mps", "out of range"),
    (("schedule", 0, "gain"), 1, "schedule[0].gain", "unknown key"),
    (("schedule", 0, "L"), _DELETE, "schedule[0].L", "missing"),
    (("schedule",), [], "schedule", "non-empty"),
    (("format",), "ev3bike-gains/2", "format", "ev3bike-gains/1"),
    (("sample_time_s",), 0, "sample_time_s", "out of range"),
    (("output_matrix",), [[0, 1, 0, 0]], "output_matrix", "2x4"),
    (("extra",), 1, "extra", "unknown key"),
    (("machine", "kick_down_pct"), 120, "machine.kick_down_pct", "out of range"),
    (("machine", "kick_down_pct"), 20.5, "machine.kick_down_pct", "integer"),
    (("machine", "slow_read_every"), 3, "machine.slow_read_every", "out of range"),
    (("machine", "fall_lean_deg"), 0, "machine.fall_lean_deg", "out of range"),
    (("machine", "time_limit_s"), -1, "machine.time_limit_s", "out of range"),
    (("machine", "obstacle_cm"), "near", "machine.obstacle_cm", "number"),
    (("machine", "kick_down_speed_mps"), 0.4, "machine.kick_down_speed_mps", "below kick_up_speed_mps"),
    (("machine", "overrun_limit"), _DELETE, "machine.overrun_limit", "missing"),
    (("machine", "turbo"), 1, "machine.turbo", "unknown key"),
    (("hardware", "steer", "port"), "in1", "hardware.steer.port", "motor"),
    (("hardware", "steer", "sign"), 2, "hardware.steer.sign", "1 or -1"),
    (("hardware", "steer", "gear"), 0, "hardware.steer.gear", "out of range"),
    (("hardware", "gyros"), [], "hardware.gyros", "one or two"),
    (("hardware", "gyros", 0, "port"), "outC", "hardware.gyros[0].port", "sensor"),
    (("hardware", "ultrasonic", "port"), "in2", "hardware.ultrasonic.port", "already used"),
    (("hardware", "drive", "wheel_radius_m"), 4, "hardware.drive.wheel_radius_m", "out of range"),
    (("excitation",), {"kind": "sine"}, "excitation.kind", "none, prbs or chirp"),
    (("excitation",), {"kind": "prbs", "amplitude": 0.05, "period_ticks": 5}, "excitation.seed", "missing"),
    (("excitation",), {"kind": "chirp", "amplitude": 0.05, "f0_hz": 0.5, "f1_hz": 80, "duration_s": 8},
     "excitation.f1_hz", "out of range"),
    (("excitation",), {"kind": "none", "amplitude": 0.1}, "excitation.amplitude", "unknown key"),
]


@pytest.mark.parametrize("path,value,key,words", BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_value_is_refused_naming_the_key(gains_doc, gains_file, path, value, key, words):
    _set(gains_doc, path, value)
    source = gains_file(gains_doc)
    with pytest.raises(ConfigError) as info:
        load_gains(source)
    assert info.value.key == key
    assert words in info.value.problem
    assert str(info.value).startswith(source + ": " + key + ": ")


def test_unsorted_schedule_is_refused(gains_doc, gains_file):
    entry = dict(gains_doc["schedule"][0])
    slower = dict(entry, speed_mps=0.3)
    gains_doc["schedule"] = [entry, slower]
    with pytest.raises(ConfigError) as info:
        load_gains(gains_file(gains_doc))
    assert info.value.key == "schedule[1].speed_mps" and "sorted" in info.value.problem


def test_unstable_closed_loop_is_refused_unless_forced(gains_doc, gains_file):
    gains_doc["schedule"][0]["closed_loop_max_abs_eig"] = 1.02
    with pytest.raises(ConfigError) as info:
        load_gains(gains_file(gains_doc))
    assert info.value.key == "schedule[0].closed_loop_max_abs_eig"
    # what to do, named as the file has it (the key the next lines set), not as "the design tool's forced"
    assert info.value.problem.endswith("; to ride it anyway, set provenance.forced: true in the file "
                                       "(what ev3bike design --force writes)")
    gains_doc["provenance"]["forced"] = True
    g = load_gains(gains_file(gains_doc))
    assert g.warnings and "unstable" in g.warnings[0]


def test_malformed_yaml_names_the_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("format: ev3bike-gains/1\nschedule: [1, 2\nmachine: {}\n")
    with pytest.raises(ConfigError) as info:
        load_gains(str(path))
    assert info.value.key == "(yaml)" and "line" in info.value.problem


def test_yaml_tags_are_not_executed(tmp_path):
    path = tmp_path / "evil.yaml"
    path.write_text("format: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigError) as info:
        load_gains(str(path))
    assert info.value.key == "(yaml)"


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_gains(str(tmp_path / "nope.yaml"))
    assert "cannot read" in info.value.problem


def test_column_vectors_and_row_gains_are_accepted(gains_doc, gains_file):
    e = gains_doc["schedule"][0]
    flat_bd, flat_k = list(e["Bd"]), list(e["K"])
    e["Bd"] = [[b] for b in flat_bd]
    e["K"] = [flat_k]
    g = load_gains(gains_file(gains_doc))
    assert g.schedule[0].Bd == pytest.approx(flat_bd)
    assert g.schedule[0].K == pytest.approx(flat_k)


def test_null_time_limit_means_until_an_obstacle(gains_doc, gains_file):
    gains_doc["machine"]["time_limit_s"] = None
    assert load_gains(gains_file(gains_doc)).machine.time_limit_s is None


def test_bracket_interpolates_and_clamps():
    speeds = [0.3, 0.4, 0.6]
    assert bracket(speeds, 0.1) == (0, 0, 0.0)
    assert bracket(speeds, 0.9) == (2, 2, 0.0)
    i, j, w = bracket(speeds, 0.5)
    assert (i, j) == (1, 2) and w == pytest.approx(0.5)
    values = [10.0, 20.0, 40.0]
    for v, expected in ((0.4, 20.0), (0.35, 15.0), (0.45, 25.0)):
        i, j, w = bracket(speeds, v)
        assert (1 - w) * values[i] + w * values[j] == pytest.approx(expected)


# -- the loops' stability, checked from the file's own matrices -------------------------------
def _spectral_radius(doc, i, which):
    """numpy's verdict (the oracle): max |eig| of entry i's controller loop or of Ad - L C.

    The controller loop is the law's: ``Ad - Bd K`` for ``lqr``; with a previous duty in the law (``K_u``,
    ``Bd_prev``: ``lqr_delay``, ``lqr_current``) the loop over ``[x; u_prev]``, ``[[Ad - Bd K, Bd_prev - Bd K_u],
    [-K, -K_u]]`` (docs/design.md, "Latency and chatter"), built here with numpy's blocks, not the brick's lists.
    A design tuned on that loop as a whole (the default's 2-ms sheet, ``ev3bike design --tune``) need not make
    ``Ad - Bd K`` stable."""
    import numpy as np
    e = doc["schedule"][i]
    ad = np.array(e["Ad"], float)
    if which == "K":
        bd, k = np.ravel(e["Bd"]), np.ravel(e["K"])
        m = ad - np.outer(bd, k)
        if "K_u" in e:
            ku, bprev = float(e["K_u"]), np.ravel(e["Bd_prev"])
            m = np.block([[m, (bprev - bd * ku)[:, None]], [-k[None, :], np.array([[-ku]])]])
    else:
        m = ad - np.array(e["L"], float) @ np.array(doc["output_matrix"], float)
    return max(abs(np.linalg.eigvals(m)))


@pytest.mark.parametrize("edit", ["zero", "flipped"])
def test_a_destabilising_hand_edited_K_is_refused_naming_the_key(default_doc, gains_file, edit):
    """The stored closed_loop_max_abs_eig is left as it was: the loader must not trust it."""
    i = 1
    k = default_doc["schedule"][i]["K"]
    default_doc["schedule"][i]["K"] = [0.0] * 4 if edit == "zero" else [-v for v in k]
    assert _spectral_radius(default_doc, i, "K") > 1.0            # numpy agrees it is unstable
    assert default_doc["schedule"][i]["closed_loop_max_abs_eig"] < 1.0
    with pytest.raises(ConfigError) as info:
        load_gains(gains_file(default_doc))
    assert info.value.key == "schedule[%d].K" % i
    speed = default_doc["schedule"][i]["speed_mps"]
    assert info.value.problem.startswith("does not stabilise the model at %g m/s: " % speed)
    assert info.value.problem.endswith("; to ride it anyway, set provenance.forced: true in the file "
                                       "(what ev3bike design --force writes)")


def test_a_destabilising_L_is_refused_naming_the_key(default_doc, gains_file):
    default_doc["schedule"][0]["L"] = [[0.0, 0.0]] * 4
    assert _spectral_radius(default_doc, 0, "L") > 1.0
    with pytest.raises(ConfigError) as info:
        load_gains(gains_file(default_doc))
    assert info.value.key == "schedule[0].L" and "does not stabilise" in info.value.problem


def test_forced_loads_a_destabilising_K_with_a_warning(default_doc, gains_file):
    default_doc["schedule"][2]["K"] = [0.0] * 4
    default_doc["provenance"]["forced"] = True
    g = load_gains(gains_file(default_doc))
    assert any(w.startswith("schedule[2].K does not stabilise") for w in g.warnings)


def test_forced_warning_reaches_stderr(default_doc, gains_file, tmp_path):
    import io
    from onboard_scripted import ScriptedHardware
    from ev3bike.onboard.main import main
    default_doc["schedule"][2]["K"] = [0.0] * 4
    default_doc["provenance"]["forced"] = True
    default_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.2)
    err = io.StringIO()
    main(["--once", "--gains", gains_file(default_doc), "--log-dir", str(tmp_path / "logs")],
         hardware_factory=lambda a, b: ScriptedHardware(), out=io.StringIO(), err=err, stdin=io.StringIO(""))
    assert "ev3bike: warning: schedule[2].K does not stabilise" in err.getvalue()


def test_the_default_gains_pass_the_check_and_numpy_agrees(default_doc):
    load_gains(DEFAULT_GAINS)
    for i in range(len(default_doc["schedule"])):
        assert _spectral_radius(default_doc, i, "K") < 1.0 and _spectral_radius(default_doc, i, "L") < 1.0


def test_charpoly_and_schur_cohn_match_numpy_on_random_matrices():
    """Faddeev-LeVerrier against numpy.poly, the Schur-Cohn verdict against numpy's eigenvalues."""
    import numpy as np
    from ev3bike.onboard.stability import charpoly, schur_stable
    rng = np.random.default_rng(7)
    verdicts = []
    for _ in range(300):
        a = rng.normal(size=(4, 4)) * rng.uniform(0.1, 0.6)
        coeffs = charpoly(a.tolist())
        assert coeffs == pytest.approx(list(np.poly(a)), abs=1e-9)
        radius = max(abs(np.linalg.eigvals(a)))
        if abs(radius - 1.0) > 1e-6:
            verdicts.append(radius < 1.0)
            assert schur_stable(coeffs) == (radius < 1.0), radius
    assert 30 < sum(verdicts) < len(verdicts) - 30        # both verdicts were exercised


def _faddeev_leverrier_written_out(a):
    """The recursion of stability.charpoly's docstring, each step's whole product A M_k, each entry
    ``sum([a[i][k] * m[k][j] for k ...])`` (the loader's form before it took the last trace alone)."""
    n = len(a)
    coeffs, am = [1.0], [[0.0] * n for _ in range(n)]
    for k in range(1, n + 1):
        m = [[am[i][j] + (coeffs[-1] if i == j else 0.0) for j in range(n)] for i in range(n)]
        am = [[sum([a[i][q] * m[q][j] for q in range(n)]) for j in range(n)] for i in range(n)]
        coeffs.append(-sum(am[i][i] for i in range(n)) / k)
    return coeffs


def test_charpoly_is_the_recursion_written_out_to_the_bit():
    """The loader's verdict and message on any file are those of the whole recursion: the same floats
    (signs of zero included: repr), on the shipped files' loops and on matrices with zeros and ints."""
    import random
    from ev3bike.onboard.laws import law_of
    from ev3bike.onboard.stability import _loop_matrices, charpoly
    matrices = []
    for path in (DEFAULT_GAINS, DELAY_GAINS):
        g = load_gains(path)
        for e in g.schedule:
            matrices += _loop_matrices(law_of(g.schedule), e, g.output_matrix)[1:]
    rng = random.Random(3)
    for _ in range(400):
        n = rng.choice([2, 4, 5, 6])
        matrices.append([[rng.choice([0.0, -0.0, 1, -2, rng.gauss(0, 1), rng.gauss(0, 1) * 1e-8])
                          for _ in range(n)] for _ in range(n)])
    for bad in (math.inf, -math.inf, math.nan):          # not a loader's (its numbers are finite): as written out too
        matrices.append([[1.0, bad, 0.0], [0.5, -0.0, 2.0], [0.0, 1.0, -3.0]])
    assert {len(m) for m in matrices} >= {3, 4, 5}
    for m in matrices:
        assert repr(charpoly(m)) == repr(_faddeev_leverrier_written_out(m)), m


def test_charpoly_takes_its_first_product_as_the_matrix_itself(monkeypatch):
    """A M_1 = A (M_1 = I): no product for it where A is finite (n - 2 products for n x n, the last step a
    trace), the product where it is not."""
    from ev3bike.onboard import stability
    products = []
    real = stability._matmul
    monkeypatch.setattr(stability, "_matmul", lambda a, b: (products.append(len(a)), real(a, b))[1])
    stability.charpoly([[0.1 * (i + j) - 0.3 for j in range(5)] for i in range(5)])
    assert products == [5, 5, 5]
    del products[:]
    stability.charpoly([[1.0, math.inf], [0.0, 1.0]])
    assert products == [2]
