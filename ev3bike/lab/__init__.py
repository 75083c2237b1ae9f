"""The model lab (PC): compare a model with a ride, locate its errors, find the missing effect.

    >>> from ev3bike.lab import read_log, load_model, compare, diagnose, fit_and_add
    >>> log = read_log("logs/ride-20261213-101500.csv")
    >>> c = compare(log, load_model("lego"))     # c.fit[10] -> [steer %, gyro %]; c.plot("out/")
    >>> d = diagnose(log, load_model("lego"))    # d.verdict, d.best.value, d.best.stderr, d.ranking
    >>> new, fit = fit_and_add(log, load_model("lego"), d.best.name)
    >>> r = report(log, [load_model("lego"), new], "report.html")   # r.headlines; shows inline in a notebook

See ``docs/lab.md``.

The names are imported on first use (:mod:`ev3bike.lazy`): the ``ev3bike`` command imports
``ev3bike.lab.cli`` for every command, and ``ev3bike.lab.add`` alone brings scipy (~3 s).
"""
from ev3bike.lazy import lazy_exports

__all__ = lazy_exports(__name__, {
    "EffectEstimator": ".add", "fit_and_add": ".add", "write_model": ".add",
    "Comparison": ".compare", "compare": ".compare",
    "Diagnosis": ".diagnose", "diagnose": ".diagnose",
    "RideLog": "ev3bike.logs", "read_log": "ev3bike.logs",
    "MotorId": ".motorid", "motor_id": ".motorid", "thesis_check": ".motorid",
    "Report": ".report", "report": ".report",
    "LabModel": "ev3bike.physics.model", "load_model": "ev3bike.physics.model", "nominal_model": "ev3bike.physics.model",
})
