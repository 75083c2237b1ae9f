"""The one loader of the thesis's reference numbers for every test (tests/data/thesis/README.md).

GNU Octave's output of the thesis's Appendix A script (``tests/data/thesis/appendix-a.m``,
variant ``corrected`` unless named) at the design speed 0.531 m/s and at 0.3, 0.4, 0.6 m/s.
"""
import json
import os

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "thesis")
#: the thesis's own script, OCR-repaired (runs in GNU Octave with the control package)
SCRIPT = os.path.join(DATA, "appendix-a.m")

#: speed (m/s) -> reference file
REFERENCE_FILES = {
    0.531: "reference-corrected.json",
    0.3: "reference-corrected-v0.3.json",
    0.4: "reference-corrected-v0.4.json",
    0.6: "reference-corrected-v0.6.json",
}
SPEEDS = sorted(REFERENCE_FILES)


def reference(speed=0.531, variant="corrected"):
    """Octave's output at ``speed`` (one of :data:`SPEEDS`); ``variant="literal"``: the script as printed (0.531 only)."""
    name = "reference-literal.json" if variant == "literal" else REFERENCE_FILES[speed]
    with open(os.path.join(DATA, name)) as handle:
        return json.load(handle)
