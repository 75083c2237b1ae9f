"""The control laws a gains file can choose (``controller: {kind: ...}``) and the keys each needs.

Each kind names the extra keys its schedule entries carry beyond ``speed_mps,
K, Ad, Bd, L, closed_loop_max_abs_eig`` and how the loader reads them
(``"number"`` or ``"column4"``). :class:`ev3bike.onboard.controller.SteerController`
and :class:`ev3bike.onboard.estimator.KalmanPredictor` run the law.

- ``lqr``: the thesis (3.1): ``u = -K x[k|k-1]``,
  ``x[k+1|k] = Ad x + Bd u[k] + L (y - C x)``.
- ``lqr_delay``: the duty reaches the motor ``latency_s`` after the sensors are
  read, so the state carries the previous duty (Astrom & Wittenmark,
  Computer-Controlled Systems, sec. 2.3; ``ev3bike.design.delay``):
  ``u = -K x[k|k-1] - K_u u[k-1]``,
  ``x[k+1|k] = Ad x + Bd u[k] + Bd_prev u[k-1] + L (y - C x)``.
  With a delay of a tick or more the state carries the last h duties: ``K_u``
  is then a list of h gains and ``Bd_prev`` h rows of 4 (one column per past
  duty, ``u[k-1]`` first).

A new law: one entry here and its arithmetic in the controller and estimator
(``docs/architecture.md``, "how to add a control law").

Python 3.5, standard library only.
"""

KINDS = {
    "lqr": (),
    "lqr_delay": (("K_u", "history"), ("Bd_prev", "history_columns")),
}

DEFAULT_KIND = "lqr"   # a gains file without a controller section is the thesis's

#: Optional compensations of any law (``controller: {kind: ..., deadzone: 0.08}``), duty fractions
#: in [0, 0.5]; :class:`ev3bike.onboard.controller.SteerController` adds them after the law:
#: ``deadzone`` in the direction of the law's duty (the dead zone's inverse), ``friction_duty``
#: in the direction of the estimated steer rate (a Coulomb-friction feed-forward).
COMPENSATIONS = ("deadzone", "friction_duty")
