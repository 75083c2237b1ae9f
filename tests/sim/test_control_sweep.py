"""benchmarks/control.py's sweeps in several processes (``--jobs``) give the figures of one process.

Each ride is deterministic (its seed, its gains file, its world), whichever process rides it: the
table must be the same to the bit, in the same order. Run as the user runs it, a real process.
"""
import json
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONTROL = os.path.join(REPO, "benchmarks", "control.py")


def _sweep(tmp_path, jobs, *extra):
    out = str(tmp_path / ("jobs%d.json" % jobs))
    done = subprocess.run([sys.executable, CONTROL, "--seeds", "1", "--duration", "2", "--latencies-ms", "0,6",
                           "--jobs", str(jobs), "--json", out] + list(extra),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out) as f:
        return json.load(f), done.stdout


@pytest.mark.slow          # twelve rides in four processes: minutes on a loaded 2-core machine
def test_a_sweep_in_two_processes_gives_the_figures_of_one(tmp_path):
    one, _ = _sweep(tmp_path, 1, "--hidden", "deadzone:width=0.08")
    two, printed = _sweep(tmp_path, 2, "--hidden", "deadzone:width=0.08")
    assert [(r["case"], r["design"]) for r in two["table"]] == [
        (case, design) for case in ("latency 0 ms", "latency 6 ms", "hidden deadzone:width=0.08")
        for design in ("thesis", "new")]
    assert two["table"] == one["table"]
    assert (one["speed"]["jobs"], two["speed"]["jobs"]) == (1, 2)
    # six rides, each calibrating (3 s) and lifting off before its 2 s: the simulated seconds are the
    # logs' rows, the same however the rides were shared out
    assert two["speed"]["simulated_s"] == one["speed"]["simulated_s"] > 6 * 5.0
    assert "sweep: %.0f s simulated" % two["speed"]["simulated_s"] in printed


@pytest.mark.slow
def test_an_envelope_in_two_processes_gives_the_sizes_of_one(tmp_path):
    # one effect's chain per process: the largest size each design survives, as in one process
    one, _ = _sweep(tmp_path, 1, "--envelope")
    two, _ = _sweep(tmp_path, 2, "--envelope")
    assert sorted(two["envelope"]) == sorted(["delay", "gain_low", "gain_high", "backlash", "deadzone", "coulomb"])
    assert two["envelope"] == one["envelope"]
    # how each design rides at its largest size: figures exactly where a size survived, the same in two processes
    assert two["envelope_edge"] == one["envelope_edge"]
    for key, sizes in two["envelope"].items():
        for name, best in sizes.items():
            at = two["envelope_edge"][key][name]
            assert (at is None) == (best is None)
            assert at is None or (0 <= at["saturated"] <= 1 and at["duty_rms_pct"] > 0 and at["lean_rms_deg"] > 0)
    assert two["speed"]["simulated_s"] == one["speed"]["simulated_s"]


def test_the_envelope_rides_at_the_latency_it_is_given(tmp_path):
    """``--envelope-latency-ms``: the envelope's rides at that steer latency (the runtime measures it, and a
    law scheduled on it follows): one 2-s ride with a 0.01-s hidden delay at 9 ms is not the ride at the
    default 2 ms, and the same at 2 ms given or not (the simulated bike's default latency)."""
    from benchmark_modules import load
    control = load("control")
    gains = control.ride_gains(os.path.join(REPO, "gains", "default.yaml"), 2.0, str(tmp_path))

    def edge(*world):
        return control.envelope_edge(("delay", gains, [1], 2.0, str(tmp_path), [0.01]) + ((world,) if world else ()))
    default, at2, at9 = edge(), edge("steer_latency_s=0.002"), edge("steer_latency_s=0.009")
    assert default[0] == at2[0] == at9[0] == 0.01                    # up at that size, every one
    assert at2 == default
    assert at9[2]["duty_rms_pct"] != default[2]["duty_rms_pct"]


def test_an_envelope_latency_outside_the_tick_is_one_line_before_any_ride():
    done = subprocess.run([sys.executable, CONTROL, "--envelope", "--envelope-latency-ms", "10"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines()[-1].endswith(
        "--envelope-latency-ms: 10 is not a latency in [0, 10) ms (within the tick)")


def test_an_envelope_latency_without_the_envelope_is_one_line_before_any_ride():
    """Without --envelope the rides are the latency table's or the lab model's: the option would be dropped."""
    done = subprocess.run([sys.executable, CONTROL, "--envelope-latency-ms", "9"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines()[-1].endswith("--envelope-latency-ms: only with --envelope "
                                                         "(the table's latencies are --latencies-ms)")


def test_a_ride_with_two_gyros_samples_the_lean_of_the_world_it_rides(tmp_path):
    """control.py's lean RMS samples the true lean of the world the ride is on: the fake backend makes
    a new world when the gains file has two gyros (thesis 3.3), and a lean read from the first one
    would be its standstill, one value all ride."""
    from benchmark_modules import load          # by path: "import control" may find python-control
    control = load("control")
    with open(os.path.join(REPO, "gains", "default.yaml")) as f:
        text = f.read()
    one = "gyros:     [{port: in2, sign: 1}]"
    assert one in text
    two = str(tmp_path / "two.yaml")
    with open(two, "w") as f:
        f.write(text.replace(one, "gyros:     [{port: in2, sign: 1}, {port: in3, sign: 1}]"))
    cols, lean, status, _ = control.ride(control.ride_gains(two, 4.0, str(tmp_path)), 1, (), str(tmp_path))
    assert status == 0 and len(lean) == len(cols["tick"]) > 300
    assert len(set(lean.tolist())) > 100 and 0.0 < abs(lean).max() < 0.2     # the bike's lean as it rides
