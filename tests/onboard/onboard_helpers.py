"""Helpers for the onboard tests: paths, a gains document from the thesis reference, writing it."""
import os

import yaml

from thesis_reference import reference

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_GAINS = os.path.join(REPO, "gains", "default.yaml")     # the default law, lqr_current_by_latency
DELAY_GAINS = os.path.join(REPO, "gains", "delay.yaml")         # the law on the prediction, lqr_delay


def reference_gains_document():
    """A one-entry gains document from the thesis script's output at 0.531 m/s.

    Ad, Bd (its first column: u), K (lqrd) and L (kalman 'delayed') are
    Octave's numbers in ``tests/data/thesis/reference-corrected.json``; the machine,
    hardware and excitation sections are docs/architecture.md's example.
    """
    ref = reference(0.531)
    return {
        "format": "ev3bike-gains/1",
        "provenance": {"tool": "tests", "params": "lego", "forced": False},
        "sample_time_s": 0.01,
        "output_matrix": [[0, 1, 0, 0], [0, 0, 0.985, 0]],
        "schedule": [{
            "speed_mps": ref["V"],
            "K": ref["K_lqrd"][0],
            "Ad": ref["Ad"],
            "Bd": [row[0] for row in ref["Bd"]],
            "L": ref["L_kalman_dt_delayed"],
            "closed_loop_max_abs_eig": max(abs(e[0]) for e in ref["closed_loop_eig_lqrd"]),
        }],
        "machine": {
            "calibrate_s": 3.0, "kick_down_pct": 20, "kick_stall_ticks": 20, "kick_up_deg": 30,
            "kick_up_speed_mps": 0.30, "kick_down_speed_mps": 0.22, "drive_pct": 90,
            "steer_cutoff_deg": 200, "obstacle_cm": 40, "time_limit_s": 10.0, "stop_ramp_s": 1.0,
            "fall_lean_deg": 45, "overrun_limit": 10, "slow_read_every": 10,
        },
        "hardware": {
            "steer": {"port": "outA", "sign": 1, "gear": 1.0},
            "drive": {"port": "outB", "sign": 1, "wheel_radius_m": 0.041},
            "kickstand": {"port": "outD", "sign": 1},
            "gyros": [{"port": "in2", "sign": 1}],
            "ultrasonic": {"port": "in4"},
        },
        "excitation": {"kind": "none"},
    }


def write_gains(path, doc):
    with open(str(path), "w") as f:
        yaml.safe_dump(doc, f)
    return str(path)


class EditingKeyboard(object):
    """The resident program's stdin: a real pipe (for select()) holding one Enter per text; each
    Enter also writes the next of ``texts`` into ``path``, as a user editing the gains file between
    rides would."""

    def __init__(self, path, texts):
        read_fd, write_fd = os.pipe()
        os.write(write_fd, b"\n" * len(texts))
        os.close(write_fd)
        self.f = os.fdopen(read_fd)
        self.path = path
        self.texts = list(texts)
        self.presses = 0

    def fileno(self):
        return self.f.fileno()

    def readline(self):
        line = self.f.readline()
        if self.presses < len(self.texts):
            with open(self.path, "w") as g:
                g.write(self.texts[self.presses])
        self.presses += 1
        return line



def sheet_document(latency_s, speeds_mps):
    """``ev3bike design --current-estimate``'s law (lqr_current) designed at ``latency_s`` over ``speeds_mps``:
    the design tool's own functions and writer, parsed back."""
    from ev3bike.design.gainsfile import render_gains
    from ev3bike.design.schedule import DesignSettings, design_schedule
    from ev3bike.physics import load_params
    p = load_params("lego")
    s = design_schedule(p, speeds_mps, settings=DesignSettings.from_params(p, current=True, latency_s=latency_s))
    return yaml.safe_load(render_gains(s, date="2000-01-01T00:00:00Z"))


def by_latency_document(sheets):
    """A ``controller.kind: lqr_current_by_latency`` document from lqr_current documents ``{latency_s: doc}``:
    each sheet's entries labelled with its latency, sorted by (latency_s, speed_mps), the model's hash
    recomputed by the brick's own :func:`ev3bike.onboard.gains.model_digest` (as the design tool writes it)."""
    import copy
    from ev3bike.onboard.gains import model_digest
    latencies = sorted(sheets)
    doc = copy.deepcopy(sheets[latencies[0]])
    doc["controller"] = {"kind": "lqr_current_by_latency"}
    doc["schedule"] = [dict(e, latency_s=lat) for lat in latencies for e in copy.deepcopy(sheets[lat]["schedule"])]
    doc["provenance"]["model_sha256"] = model_digest(doc["output_matrix"], doc["schedule"])
    return doc
