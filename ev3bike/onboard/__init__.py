"""The onboard runtime: what ``python3 -m ev3bike`` runs on the brick (CPython 3.5).

Standard library and ``yaml`` only; no numpy. Modules, one job each:
``gains`` (load and validate the gains file), ``estimator`` (Kalman predictor),
``controller`` (u = -K x), ``excitation`` (PRBS / chirp dither), ``loop``
(fixed-rate deadlines), ``log`` (integer CSV), ``statemachine`` (calibrate ->
run -> stop), ``main`` (the command line and resident mode).
"""
