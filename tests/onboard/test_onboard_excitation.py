"""PRBS and chirp dither: deterministic, integer, what they claim to be."""
import math

import pytest

from ev3bike.onboard.excitation import Chirp, NoExcitation, Prbs, make_excitation


def _take(source, n):
    return [source.next_ppm() for _ in range(n)]


def test_none_is_zero():
    assert _take(NoExcitation(), 10) == [0] * 10
    assert make_excitation({"kind": "none"}, 0.01).next_ppm() == 0


def test_prbs_is_seeded_and_deterministic():
    a = _take(Prbs(0.05, 5, seed=1), 2000)
    b = _take(Prbs(0.05, 5, seed=1), 2000)
    c = _take(Prbs(0.05, 5, seed=2), 2000)
    assert a == b and a != c
    assert set(a) == {50000, -50000}
    assert all(isinstance(v, int) for v in a)


def test_prbs_holds_each_bit_for_period_ticks_and_is_balanced():
    seq = _take(Prbs(0.1, 4, seed=12345), 40000)
    runs = [seq[i:i + 4] for i in range(0, len(seq), 4)]
    assert all(len(set(r)) == 1 for r in runs)
    bits = [r[0] > 0 for r in runs]
    # A maximal-length LFSR has (almost) as many ones as zeros and runs of length 1 half the time.
    assert abs(sum(bits) / len(bits) - 0.5) < 0.02
    changes = sum(1 for x, y in zip(bits, bits[1:]) if x != y)
    assert abs(changes / (len(bits) - 1) - 0.5) < 0.02


def test_prbs_lfsr_is_maximal_on_a_short_check():
    # The state never repeats within the first 200000 shifts (period 2^31 - 1) and never hits 0.
    p = Prbs(0.05, 1, seed=1)
    seen = set()
    for _ in range(100000):
        assert p.state not in seen and p.state != 0
        seen.add(p.state)
        p.next_ppm()
        p.next_ppm()     # period 1: every call after the first shifts once


def test_chirp_follows_the_linear_chirp_formula():
    ts, f0, f1, T, a = 0.01, 0.5, 10.0, 8.0, 0.05
    seq = _take(Chirp(a, f0, f1, T, ts), 900)
    assert all(isinstance(v, int) for v in seq)
    worst = 0.0
    for k in range(800):
        t = k * ts
        ref = a * 1e6 * math.sin(2 * math.pi * (f0 * t + (f1 - f0) * t * t / (2 * T)))
        worst = max(worst, abs(seq[k] - ref))
    # The table step (1/1024 cycle) bounds the error by 2 pi / 1024 of the amplitude.
    assert worst <= a * 1e6 * 2 * math.pi / 1024 + 2
    assert max(seq[:800]) > 0.99 * a * 1e6
    assert seq[800:] == [0] * 100


def test_make_excitation_reads_the_gains_section():
    cfg = {"kind": "prbs", "amplitude": 0.02, "period_ticks": 3, "seed": 7}
    assert _take(make_excitation(cfg, 0.01), 30) == _take(Prbs(0.02, 3, 7), 30)
    with pytest.raises(ValueError):
        Prbs(0.1, 1, seed=0)


def test_the_ride_takes_its_excitation_from_the_command_line(tmp_path):
    # python3 -m ev3bike --excitation prbs:amplitude=0.1: an identification ride without editing the gains file
    import glob
    import io
    from ev3bike.logs import read_log
    from ev3bike.onboard.main import main
    base = ["--once", "--backend", "fake", "--obstacle-m", "none", "--time-limit", "4", "--log-dir", str(tmp_path)]
    out, err = io.StringIO(), io.StringIO()
    assert main(base + ["--excitation", "prbs:amplitude=0.1"], stdin=io.StringIO(), out=out, err=err) == 0, \
        err.getvalue()
    log = read_log(glob.glob(str(tmp_path / "ride-*.csv"))[0])
    assert log.meta["excitation"] == "amplitude=0.1 kind=prbs period_ticks=5 seed=1"
    exc = log["exc_ppm"][log.free_mask()]
    assert set(exc.tolist()) <= {-100000, 0, 100000}
    assert (exc != 0).mean() > 0.9 and (exc > 0).any() and (exc < 0).any()
    err = io.StringIO()
    assert main(base + ["--excitation", "prbs:amplitude=2"], stdin=io.StringIO(), out=io.StringIO(), err=err) == 2
    assert "--excitation: excitation.amplitude: 2.0 is out of range" in err.getvalue()
