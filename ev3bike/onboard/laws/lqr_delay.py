"""``controller.kind: lqr_delay``: the law with the brick's latency in its state (``ev3bike.design.delay``).

The duty reaches the motor ``latency_s`` after the sensors are read, so over the first
part of the sample the previous duty still acts, and the state carries it (Astrom &
Wittenmark, Computer-Controlled Systems, sec. 2.3):

    u[k]       = clip(-K x[k|k-1] - K_u u[k-1] + e[k], -1, 1),   steer_pct = round(100 u[k])
    x[k+1|k]   = Ad x[k|k-1] + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])

``u[k-1]`` is the previous tick's applied duty (``steer_pct[k-1] / 100``, 0 while cut) in
the command, the duty given to the previous update in the predictor. With a delay of a
tick or more the state carries the last h duties: ``K_u`` is then a list of h gains and
``Bd_prev`` h rows of 4 (one column per past duty, ``u[k-1]`` first), and the tick takes
:func:`command_history` / :func:`update_history` (:func:`paths`); within the tick (one number,
the default gains) it keeps the shorter :func:`command` / :func:`update`.

Everything else (clip, cut, rounding; the predictor form ``F = Ad - L C``,
:func:`ev3bike.onboard.estimator.predictor_rows`) is the thesis's law's (:mod:`.lqr`), the
arithmetic written out inline in each command and update for the tick's cost.

Python 3.5, standard library only.
"""
from ev3bike.errors import ConfigError
from ev3bike.onboard.estimator import predictor_rows
from ev3bike.onboard.schedule import at_speed

KEYS = (("K_u", "history"), ("Bd_prev", "history_columns"))


def past_duties(entry):
    """h: one past duty (``K_u`` a number), or one per gain of the list ``K_u``."""
    return len(entry.K_u) if isinstance(entry.K_u, list) else 1


def check_entry(entry, previous, key, source):
    """The loader's check of an entry: as many ``Bd_prev`` rows as ``K_u`` gains, and as many as
    the entries before it (``previous``) carry."""
    h = past_duties(entry)
    rows = len(entry.Bd_prev) if isinstance(entry.Bd_prev[0], list) else 1
    if rows != h:
        raise ConfigError(key + ".Bd_prev", "has %d row(s) for %d past dut%s in K_u" % (
            rows, h, "y" if h == 1 else "ies"), source)
    if previous and past_duties(previous[0]) != h:
        raise ConfigError(key + ".K_u", "%d past duties, the first entry has %d: every entry carries the same"
                          % (h, past_duties(previous[0])), source)


def controller_loop(entry):
    """The loader's stability check: the loop over ``[x; u[k-1]; ...; u[k-h]]`` (lists).

    ``[[Ad - Bd K, Bd_prev - Bd K_u], [-K, -K_u], [shift of the past duties]]``.
    """
    ad, bd, k = entry.Ad, entry.Bd, entry.K
    loop = [[ad[i][j] - bd[i] * k[j] for j in range(4)] for i in range(4)]
    kus = entry.K_u if isinstance(entry.K_u, list) else [entry.K_u]
    cols = entry.Bd_prev if isinstance(entry.Bd_prev[0], list) else [entry.Bd_prev]
    h = len(kus)
    for i in range(4):
        loop[i].extend(cols[n][i] - bd[i] * kus[n] for n in range(h))
    loop.append([-k[0], -k[1], -k[2], -k[3]] + [-v for v in kus])
    for n in range(1, h):
        loop.append([0.0] * (4 + h))
        loop[-1][4 + n - 1] = 1.0
    return "[[Ad - Bd K, Bd_prev - Bd K_u], [-K, -K_u]]", loop


def paths(entry):
    """``(command_at, command, predictor_at, update)`` for the entries' shape: a list of past
    duties, or the one."""
    many_gains, many_columns = isinstance(entry.K_u, list), isinstance(entry.Bd_prev[0], list)
    return ((command_history_at, command_history) if many_gains else (command_at, command)) + (
        (predictor_history_at, update_history) if many_columns else (predictor_at, update))


def command_at(ctl, schedule, speed_mps):
    """``K`` and the one ``K_u`` at ``speed_mps``, negated and unpacked for the tick."""
    k, ku = at_speed(schedule, speed_mps, ("K", "K_u"))
    ctl.neg_ku = -ku
    ctl.K = list(k)
    ctl.neg_k = (-k[0], -k[1], -k[2], -k[3])


def command_history_at(ctl, schedule, speed_mps):
    """``K`` and the h gains ``K_u`` at ``speed_mps``, negated for the tick."""
    k, ku = at_speed(schedule, speed_mps, ("K", "K_u"))
    ctl.neg_kus = [-v for v in ku]
    ctl.K = list(k)
    ctl.neg_k = (-k[0], -k[1], -k[2], -k[3])


def command(ctl, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
    """:func:`ev3bike.onboard.laws.lqr.command` with the previous applied duty ``ctl.u_prev`` in the law."""
    k0, k1, k2, k3 = ctl.neg_k
    u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + ctl.neg_ku * ctl.u_prev + excitation
    if u > 1.0:
        u = 1.0
    elif u < -1.0:
        u = -1.0
    if steer_deg > ctl.cutoff_motor_deg or -steer_deg > ctl.cutoff_motor_deg:
        ctl.u_prev = 0.0
        return u, 0, True
    v = 100.0 * u
    pct = int(v + 0.5) if v >= 0.0 else -int(0.5 - v)
    ctl.u_prev = pct * 0.01
    return u, pct, False


def command_history(ctl, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
    """:func:`command` with the last h applied duties ``ctl.past`` (``u[k-1]`` first) in the law."""
    k0, k1, k2, k3 = ctl.neg_k
    past = ctl.past
    u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + excitation
    for g, p in zip(ctl.neg_kus, past):
        u += g * p
    if u > 1.0:
        u = 1.0
    elif u < -1.0:
        u = -1.0
    if steer_deg > ctl.cutoff_motor_deg or -steer_deg > ctl.cutoff_motor_deg:
        past.pop()
        past.insert(0, 0.0)
        return u, 0, True
    v = 100.0 * u
    pct = int(v + 0.5) if v >= 0.0 else -int(0.5 - v)
    past.pop()
    past.insert(0, pct * 0.01)
    return u, pct, False


def predictor_at(est, schedule, speed_mps):
    """``Ad, Bd, L`` and the one column ``Bd_prev`` at ``speed_mps``, unpacked for the tick."""
    Ad, Bd, L, bp = at_speed(schedule, speed_mps, ("Ad", "Bd", "L", "Bd_prev"))
    est.Bd_prev = bp
    est.bp = (bp[0], bp[1], bp[2], bp[3])
    predictor_rows(est, Ad, Bd, L)


def predictor_history_at(est, schedule, speed_mps):
    """``Ad, Bd, L`` and the h rows ``Bd_prev`` at ``speed_mps``, one tuple per past duty."""
    Ad, Bd, L, bp = at_speed(schedule, speed_mps, ("Ad", "Bd", "L", "Bd_prev"))
    est.Bd_prev = bp
    est.bps = [tuple(col) for col in bp]
    predictor_rows(est, Ad, Bd, L)


def update(est, u, y_steer_rad, y_gyro_radps):
    """:func:`ev3bike.onboard.laws.lqr.update` plus the previous duty's share of the sample."""
    x0, x1, x2, x3 = est.x
    r0, r1, r2, r3 = est.rows
    b0, b1, b2, b3 = est.bp
    p = est.u_prev
    est.u_prev = u
    est.x = [
        r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + b0 * p + r0[5] * y_steer_rad + r0[6] * y_gyro_radps,
        r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + b1 * p + r1[5] * y_steer_rad + r1[6] * y_gyro_radps,
        r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + b2 * p + r2[5] * y_steer_rad + r2[6] * y_gyro_radps,
        r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + b3 * p + r3[5] * y_steer_rad + r3[6] * y_gyro_radps,
    ]
    return est.x


def update_history(est, u, y_steer_rad, y_gyro_radps):
    """:func:`update` with the last h duties' shares of the sample (``est.past``, ``u[k-1]`` first)."""
    x0, x1, x2, x3 = est.x
    r0, r1, r2, r3 = est.rows
    a0 = r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + r0[5] * y_steer_rad + r0[6] * y_gyro_radps
    a1 = r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + r1[5] * y_steer_rad + r1[6] * y_gyro_radps
    a2 = r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + r2[5] * y_steer_rad + r2[6] * y_gyro_radps
    a3 = r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + r3[5] * y_steer_rad + r3[6] * y_gyro_radps
    past = est.past
    for (b0, b1, b2, b3), p in zip(est.bps, past):
        a0 += b0 * p
        a1 += b1 * p
        a2 += b2 * p
        a3 += b3 * p
    past.pop()
    past.insert(0, u)
    est.x = [a0, a1, a2, a3]
    return est.x
