"""The design's numbers against the thesis script's reference output, as a table.

Reference: ``tests/data/thesis/reference-corrected*.json``, GNU Octave's output of
the thesis's Appendix A script (``tests/data/thesis/appendix-a.m``, variant
``corrected``) at V = 0.531 (the design speed), 0.3, 0.4 and 0.6 m/s.

Run it to print the maximum relative error of every quantity:

    python tests/design/design_reference.py

The tests in ``test_design_reference.py`` use the same functions.
"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.dirname(HERE))       # tests/: the one loader of the thesis's numbers
from thesis_reference import REFERENCE_FILES, reference  # noqa: E402

# Our name -> the reference file's key
QUANTITIES = [
    ("K_lqr", "K_lqr"),
    ("K", "K_lqrd"),
    ("L", "L_kalman_dt_delayed"),
    ("P", "P_kalman_dt"),
    ("L_ct", "L_kalman_ct"),
    ("P_ct", "P_kalman_ct"),
    ("Ad", "Ad"),
    ("Bd", "Bd"),      # reference Bd is [Bd Gd] (4x3): c2d of ss(A, [B G], C, 0)
    ("closed_loop_abs_eig", "closed_loop_eig_lqrd"),
]


load_reference = reference


def rel_err(x, ref):
    """Max elementwise relative error; a zero in the reference counts against the matrix's scale."""
    x = np.asarray(x, dtype=float)
    ref = np.asarray(ref, dtype=float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    floor = 1e-12 * np.max(np.abs(ref))
    return float(np.max(np.abs(x - ref) / np.maximum(np.abs(ref), floor)))


class RefStateSpace:
    """The reference file's own A, B, G (to test the design maths without the physics)."""

    def __init__(self, ref):
        self.A = np.array(ref["A"], dtype=float)
        self.B = np.array(ref["B"], dtype=float)
        self.G = np.array(ref["G"], dtype=float)
        self.C = np.array([[0, 1, 0, 0], [0, 0, 0.985, 0]], dtype=float)  # appendix-a.m C1


def thesis_settings(ref):
    """Appendix A's weights: Ts = 0.01, Q = diag(10, 5, 10, 1), R = 1, Qn and Rn as printed in the file."""
    from ev3bike.design.schedule import DesignSettings
    return DesignSettings(0.01, np.diag([10.0, 5.0, 10.0, 1.0]), np.array([[1.0]]),
                          np.array(ref["Qn"], dtype=float), np.array(ref["Rn"], dtype=float))


def ours(design, name):
    if name == "Bd":
        return np.hstack([design.Bd, design.Gd])
    if name == "closed_loop_abs_eig":
        return np.sort(np.abs(design.closed_loop_eig))
    return getattr(design, name)


def theirs(ref, key):
    if key == "closed_loop_eig_lqrd":
        return np.sort([abs(complex(re, im)) for re, im in ref[key]])
    return ref[key]


def errors(source="physics"):
    """{quantity: {speed: relative error}} for designs from ``source``:
    'physics' (``state_space(load_params("lego"), V)``) or 'reference' (the file's A, B, G)."""
    from ev3bike.design.schedule import DesignSettings, design_at
    out = {name: {} for name, _ in QUANTITIES}
    params = None
    if source == "physics":
        from ev3bike.physics import load_params, state_space
        params = load_params("lego")
    for speed in sorted(REFERENCE_FILES):
        ref = load_reference(speed)
        if source == "physics":
            design = design_at(state_space(params, speed), DesignSettings.from_params(params, thesis=True), speed)
        else:
            design = design_at(RefStateSpace(ref), thesis_settings(ref), speed)
        for name, key in QUANTITIES:
            out[name][speed] = rel_err(ours(design, name), theirs(ref, key))
    return out


def main():
    for source in ("reference", "physics"):
        table = errors(source)
        speeds = sorted(REFERENCE_FILES)
        print("max relative error vs Octave reference (design from %s):"
              % ("the reference's A, B, G" if source == "reference" else 'state_space(load_params("lego"), V)'))
        print("  %-44s %s   %s" % ("quantity (reference key)", "  ".join("V=%-9g" % v for v in speeds), "max"))
        for name, key in QUANTITIES:
            row = table[name]
            print("  %-44s %s   %.2e" % ("%s (%s)" % (name, key) if name != key else name,
                                         "  ".join("%.2e   " % row[v] for v in speeds), max(row.values())))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, REPO)
    sys.exit(main())
