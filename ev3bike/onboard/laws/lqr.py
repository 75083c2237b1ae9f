"""``controller.kind: lqr``: the thesis's law, LQR state feedback on the Kalman prediction (3.1.1-3.1.2).

    u[k]       = clip(-K x[k|k-1] + e[k], -1, 1),   steer_pct = round(100 u[k])
    x[k+1|k]   = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1])

``K`` is the discrete (``lqrd``) gain, ``Ad, Bd, L`` the zero-order-hold plant and the
steady-state predictor gain MATLAB's ``kalman(sysd, Qn, Rn, 'delayed')`` returns, all
interpolated in the measured speed (:mod:`ev3bike.onboard.schedule`); ``e`` the optional
excitation; ``u[k]`` in the update is the duty actually applied (``steer_pct / 100``).
The steer motor is cut (duty 0) while the fork angle exceeds ``steer_cutoff_deg``
(thesis 3.2.2), compared on the integer encoder reading so that it costs no float
operation.

The update is computed in predictor form, ``x+ = F x + Bd u + L y`` with
``F = Ad - L C`` formed once per operating point: 28 multiplications and 24 additions
per tick in plain Python floats (the brick has no FPU; numpy's per-call overhead is
larger than this whole product).

The functions take the controller (``ctl``) or the estimator (``est``) first: they are
bound to them as methods (:mod:`ev3bike.onboard.laws`).

Python 3.5, standard library only.
"""
from ev3bike.onboard.estimator import predictor_rows
from ev3bike.onboard.schedule import at_speed

KEYS = ()


def past_duties(entry):
    """0: the thesis's law keeps no past duty."""
    return 0


def controller_loop(entry):
    """The loader's stability check: ``("Ad - Bd K", Ad - Bd K)``, the loop this law closes (lists)."""
    ad, bd, k = entry.Ad, entry.Bd, entry.K
    return "Ad - Bd K", [[ad[i][j] - bd[i] * k[j] for j in range(4)] for i in range(4)]


def command_at(ctl, schedule, speed_mps):
    """The command's gain at ``speed_mps``: ``ctl.K`` and its negation, unpacked."""
    k = at_speed(schedule, speed_mps, ("K",))[0]
    ctl.K = list(k)
    ctl.neg_k = (-k[0], -k[1], -k[2], -k[3])


def command(ctl, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
    """``(u, steer_pct, cut)`` for the estimate ``x``, the excitation and the raw steer reading
    (this tick's readings in SI, ``y_*``, are not used by this law).

    ``u`` is the duty fraction before rounding (excitation included, clipped);
    ``steer_pct`` the int duty to write (0 while cut).
    """
    k0, k1, k2, k3 = ctl.neg_k
    u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + excitation
    if u > 1.0:
        u = 1.0
    elif u < -1.0:
        u = -1.0
    if steer_deg > ctl.cutoff_motor_deg or -steer_deg > ctl.cutoff_motor_deg:
        return u, 0, True
    # round half away from zero with int(): one builtin call fewer than round()
    v = 100.0 * u
    return u, (int(v + 0.5) if v >= 0.0 else -int(0.5 - v)), False


def predictor_at(est, schedule, speed_mps):
    """The predictor's matrices at ``speed_mps``."""
    Ad, Bd, L = at_speed(schedule, speed_mps, ("Ad", "Bd", "L"))
    predictor_rows(est, Ad, Bd, L)


def update(est, u, y_steer_rad, y_gyro_radps):
    """Advance ``est.x`` from x[k|k-1] to x[k+1|k] with the applied ``u`` and the measurement."""
    x0, x1, x2, x3 = est.x
    r0, r1, r2, r3 = est.rows
    est.x = [
        r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + r0[5] * y_steer_rad + r0[6] * y_gyro_radps,
        r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + r1[5] * y_steer_rad + r1[6] * y_gyro_radps,
        r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + r2[5] * y_steer_rad + r2[6] * y_gyro_radps,
        r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + r3[5] * y_steer_rad + r3[6] * y_gyro_radps,
    ]
    return est.x
