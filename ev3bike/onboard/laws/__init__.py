"""The control laws a gains file can choose (``controller: {kind: ...}``): one module each, one table.

:data:`LAWS` maps each kind to its module. A law's module holds all of the law:

- ``KEYS``: the keys its schedule entries carry beyond ``speed_mps, K, Ad, Bd, L,
  closed_loop_max_abs_eig``, each with the type the loader reads it as (``"number"``,
  ``"column4"``, ``"history"``, ``"history_columns"``, ...: :mod:`ev3bike.onboard.schema`).
  Each is also a row ``schedule[].NAME`` (need ``kind:KIND``) of the gains file's table
  ``ev3bike.onboard.schema.TABLE``, with its range, unit and the writer's comment, and a
  row in docs/gains.md (tests/onboard/test_onboard_schema.py checks all three agree);
- ``past_duties(entry)``: how many past duties the law keeps (0: none);
- ``controller_loop(entry)``: ``(text, matrix)``, the loop the law closes over its state, for
  the loader's stability check (:mod:`ev3bike.onboard.stability`);
- optionally ``check_entry(entry, previous, key, source)``: the loader's checks across the
  law's keys (raise :class:`ev3bike.errors.ConfigError` naming ``key``'s part);
- ``command_at(ctl, schedule, speed_mps)`` and ``command(ctl, x, excitation, steer_deg, y_steer_rad=0.0,
  y_gyro_radps=0.0)`` (a law with ``READS_NOW = True`` gets this tick's readings as the predictor takes
  them; for the others the tick leaves them out and converts them only after the duty is written):
  the command's constants at a speed and the command itself, which
  :class:`ev3bike.onboard.controller.SteerController` takes as its own methods
  (``ctl`` is the controller; the command returns ``(u, steer_pct, cut)``, keeps its past
  duties in ``ctl.u_prev`` / ``ctl.past``);
- ``predictor_at(est, schedule, speed_mps)`` and ``update(est, u, y_steer_rad, y_gyro_radps)``:
  the same for :class:`ev3bike.onboard.estimator.KalmanPredictor` (``est.x`` is the estimate);
- optionally ``check_schedule(entries, source)``: the law orders its entries itself (a grid, one sheet
  per latency: ``lqr_current_by_latency``), in place of the loader's check that speeds increase;
- optionally ``MeasuredLatency`` (a law scheduled on the measured steer latency): a class of the
  law's filter, ``MeasuredLatency(schedule)``, whose ``due(latency_us)`` the state machine calls at
  each drive slot, after the write, with that tick's latency (us; ``due`` keeps the samples), and
  which gives the latency (s) the controller's and the estimator's ``set_speed(speed_mps, latency_s)``
  then take (their ``latency_s``, which the law's ``command_at`` / ``predictor_at`` read); its
  ``speed_meter(wheel_radius_m)`` is the speed meter the state machine then uses (the ride cannot start
  without it); and the module's ``used_latencies_s``, the same rule on a log's rows, is what the lab's
  replays (:mod:`ev3bike.lab.closedloop`) call;
- optionally ``paths(entry)``: ``(command_at, command, predictor_at, update)`` for entries
  shaped like ``entry``, when the law has a faster tick for some (``lqr_delay``: one past
  duty, not a list).

Bound as methods, the law's functions cost the tick what a method of the controller costs:
one Python call each for the command and the update. The brick, the lab's closed-loop
predictor (:mod:`ev3bike.lab.closedloop`) and the test rides all run these functions.

A new law: its module here and one line in :data:`LAWS` (``docs/architecture.md``,
"How to add a control law"); the design that writes its keys lives in ``ev3bike/design/``.

Python 3.5, standard library only.
"""
import sys

#: kind -> the law's module (its name, imported on first use: a ride imports only its own law;
#: or the module object itself), the one table the loader, controller and estimator read
LAWS = {
    "lqr": "ev3bike.onboard.laws.lqr",
    "lqr_delay": "ev3bike.onboard.laws.lqr_delay",
    "lqr_current": "ev3bike.onboard.laws.lqr_current",
    "lqr_current_by_latency": "ev3bike.onboard.laws.lqr_current_by_latency",
}

DEFAULT_KIND = "lqr"   # a gains file without a controller section is the thesis's

#: Optional compensations of any law (``controller: {kind: ..., deadzone: 0.08}``), duty fractions
#: in [0, 0.5]; :class:`ev3bike.onboard.controller.SteerController` adds them after the law:
#: ``deadzone`` in the direction of the law's duty (the dead zone's inverse), ``friction_duty``
#: in the direction of the estimated steer rate (a Coulomb-friction feed-forward).
COMPENSATIONS = ("deadzone", "friction_duty")


def law(kind):
    """The module of the law ``kind`` (``KeyError`` for a kind :data:`LAWS` does not have)."""
    entry = LAWS[kind]
    if isinstance(entry, str):
        __import__(entry)        # the import statement's own path (``-X importtime`` counts it)
        entry = sys.modules[entry]
    return entry


def kind_of(schedule):
    """The kind of law ``schedule`` is for.

    The loader's schedule names it (:class:`ev3bike.onboard.schedule.GainSchedule`); a plain
    list of entries (built by hand, as the test rides do) is taken as the registered kind
    whose keys the entries carry, the one with the most keys when several fit, and
    :data:`DEFAULT_KIND` of those with as many (a law without keys of its own is never
    taken for the thesis's).
    """
    kind = getattr(schedule, "kind", None)
    if kind is not None:
        return kind
    entry = schedule[0]
    fits = [(len(law(kind).KEYS), kind == DEFAULT_KIND, kind) for kind in LAWS
            if all(hasattr(entry, name) for name, _ in law(kind).KEYS)]
    return max(fits)[2]


def law_of(schedule):
    """The module of the law ``schedule`` is for (an unknown kind: ``KeyError`` naming it)."""
    return law(kind_of(schedule))


def paths(module, entry):
    """``(command_at, command, predictor_at, update)`` of the law ``module`` for entries shaped
    like ``entry`` (the law's own choice, if it has ``paths``)."""
    choose = getattr(module, "paths", None)
    if choose is not None:
        return choose(entry)
    return module.command_at, module.command, module.predictor_at, module.update
