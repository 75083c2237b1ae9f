"""Bicycle parameters as BicycleParameters writes them: the Meijaard et al. (2007) parameterisation.

A bicycle measured with the BicycleParameters package (Moore, Hubbard; on PyPI) comes as
the 25 parameters of the benchmark paper, Table 1: ``w, c, lam, g``, the rear wheel
``rR, mR, IRxx, IRyy``, the rear frame ``xB, zB, mB, IBxx, IByy, IBzz, IBxz``, the
front frame ``xH, zH, mH, IHxx, IHyy, IHzz, IHxz``, the front wheel ``rF, mF, IFxx, IFyy``
(SI units, ``lam`` in radians, z down). Two file forms are read:

* its YAML (``ParameterSet.to_yaml``): ``parameterization: Meijaard2007`` and the
  numbers under ``values``;
* its text files (``bicycles/<Name>/Parameters/<Name>Benchmark.txt``): one
  ``name = value+/-uncertainty`` a line (the uncertainty is dropped).

:func:`to_params_document` turns them into an ``ev3bike-params/1`` document with
the four bodies given directly (as ``data/benchmark.yaml``), no steer motor, and the
benchmark's design section, so the bicycle loads wherever a command takes a bike.
``IByy`` and ``IHyy`` do not enter the linearised equations (Meijaard 2007, section 3);
where a file leaves them out they are set to ``Ixx + Izz`` (a valid tensor).
"""
import math
import re

from ev3bike.errors import ConfigError

PARAMETERIZATION = "Meijaard2007"
REQUIRED = ("w", "c", "lam", "rR", "mR", "IRxx", "IRyy", "xB", "zB", "mB", "IBxx", "IBzz", "IBxz",
            "xH", "zH", "mH", "IHxx", "IHzz", "IHxz", "rF", "mF", "IFxx", "IFyy")
OPTIONAL = ("g", "IByy", "IHyy", "v")
#: the benchmark's own design settings (data/benchmark.yaml): a steer torque input, speeds in m/s
DESIGN = {"sample_time_s": 0.01, "Q": [1, 1, 1, 1], "R": 1, "Qn": [1.0e-3, 1.0e-3], "Rn": [1.0e-7, 5.0e-5],
          "design_speed": 5.0, "speeds": [2.0, 3.0, 4.0, 5.0, 6.0]}

#: one line of the text form: compiled by ``re`` at its first use (its cache), not when the module is imported: a
#: ride imports this module for :func:`is_meijaard_document` alone, and the compile was most of the import
_LINE = r"^\s*([A-Za-z]\w*)\s*=\s*([-+0-9.eE]+)(?:\s*\+/-\s*[-+0-9.eEnaN]+)?\s*$"


def is_meijaard_document(data):
    """True for a YAML document BicycleParameters wrote (``parameterization: Meijaard2007``)."""
    return isinstance(data, dict) and data.get("parameterization") == PARAMETERIZATION


def read_benchmark_text(text, source):
    """``{name: value}`` from a BicycleParameters ``*Benchmark.txt`` (``name = value+/-unc`` lines)."""
    values = {}
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        m = re.match(_LINE, line)
        if not m:
            raise ConfigError("line %d" % i, "expected 'name = value' or 'name = value+/-uncertainty', got %r"
                              % line.strip(), source)
        values[m.group(1)] = float(m.group(2))
    return values


def to_params_document(values, name, source):
    """An ``ev3bike-params/1`` document (a dict) for the Meijaard (2007) ``values``."""
    if not isinstance(values, dict):
        raise ConfigError("values", "expected the Meijaard 2007 parameters as a mapping", source)
    missing = [k for k in REQUIRED if k not in values]
    if missing:
        raise ConfigError(missing[0], "missing from the Meijaard 2007 parameters (need %s)" % ", ".join(REQUIRED),
                          source)
    unknown = sorted(k for k in values if k not in REQUIRED + OPTIONAL)
    if unknown:
        raise ConfigError(unknown[0], "not a Meijaard 2007 parameter (known: %s)"
                          % ", ".join(REQUIRED + OPTIONAL), source)
    p = {}
    for k, v in values.items():
        try:
            p[k] = float(getattr(v, "nominal_value", v))     # an uncertainties number: its value
        except (TypeError, ValueError):
            raise ConfigError(k, "expected a number, got %r" % (v,), source)
        if not math.isfinite(p[k]):
            raise ConfigError(k, "expected a finite number, got %r" % (v,), source)
    iby = p.get("IByy", p["IBxx"] + p["IBzz"])
    ihy = p.get("IHyy", p["IHxx"] + p["IHzz"])
    return {
        "format": "ev3bike-params/1",
        "name": name,
        "description": "Meijaard et al. (2007) parameters, as BicycleParameters writes them (%s)" % source,
        "gravity": p.get("g", 9.81),
        "wheelbase": p["w"],
        "trail": p["c"],
        "steer_axis_tilt_deg": math.degrees(p["lam"]),
        "bodies": {
            "rear_wheel": {"mass": p["mR"], "radius": p["rR"], "inertia": {"xx": p["IRxx"], "yy": p["IRyy"]}},
            "rear_frame": {"mass": p["mB"], "com": [p["xB"], 0.0, p["zB"]],
                           "inertia": [[p["IBxx"], 0.0, p["IBxz"]], [0.0, iby, 0.0], [p["IBxz"], 0.0, p["IBzz"]]]},
            "front_frame": {"mass": p["mH"], "com": [p["xH"], 0.0, p["zH"]],
                            "inertia": [[p["IHxx"], 0.0, p["IHxz"]], [0.0, ihy, 0.0], [p["IHxz"], 0.0, p["IHzz"]]]},
            "front_wheel": {"mass": p["mF"], "radius": p["rF"], "inertia": {"xx": p["IFxx"], "yy": p["IFyy"]}},
        },
        "design": dict(DESIGN),
    }
