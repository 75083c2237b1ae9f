"""The model lab (PC): compare a model with a ride, locate its errors, find the missing effect.

    >>> from ev3bike.lab import read_log, load_model, compare, diagnose, fit_and_add
    >>> log = read_log("logs/ride-20261213-101500.csv")
    >>> c = compare(log, load_model("lego"))     # c.fit[10] -> [steer %, gyro %]; c.plot("out/")
    >>> d = diagnose(log, load_model("lego"))    # d.verdict, d.best.value, d.best.stderr, d.ranking
    >>> new, fit = fit_and_add(log, load_model("lego"), d.best.name)
    >>> r = report(log, [load_model("lego"), new], "report.html")   # r.headlines; shows inline in a notebook

See ``docs/lab.md``.
"""
from ev3bike.lab.add import EffectEstimator, fit_and_add, write_model
from ev3bike.lab.compare import Comparison, compare
from ev3bike.lab.diagnose import Diagnosis, diagnose
from ev3bike.logs import RideLog, read_log
from ev3bike.lab.motorid import MotorId, motor_id, thesis_check
from ev3bike.lab.report import Report, report
from ev3bike.physics.model import LabModel, load_model, nominal_model

__all__ = ["EffectEstimator", "Comparison", "Diagnosis", "LabModel", "MotorId", "Report", "RideLog", "compare", "diagnose", "fit_and_add",
           "load_model", "motor_id", "nominal_model", "read_log", "report", "thesis_check", "write_model"]
