"""``controller.kind: lqr_current``: the latency law on the current estimate, this tick's readings in the duty.

:mod:`.lqr_delay` commands from the prediction ``x[k|k-1]``, made from the previous tick's
readings; this tick's gyro and encoder readings reach the predictor only after the duty is
written, a tick later than they could reach the duty. This law corrects the prediction with
them first (the current estimator: Franklin, Powell & Workman, *Digital Control of Dynamic
Systems*, 3rd ed., sec. 8.2.2):

    x[k|k]   = x[k|k-1] + M (y[k] - C x[k|k-1])
    u[k]     = clip(-K x[k|k] - K_u u[k-1] + e[k], -1, 1),   steer_pct = round(100 u[k])
    x[k+1|k] = Ad x[k|k-1] + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])

``M = P C' (C P C' + Rn)^-1`` is the design's filter gain (``L = Ad M``: the predictor is
:mod:`.lqr_delay`'s, unchanged). At each operating point the command is formed once as
``u = -(K - K M C) x[k|k-1] - (K M) y[k] - K_u u[k-1]``: two multiplications more per tick
than :mod:`.lqr_delay`. One past duty (a latency within the tick), as ``lqr_delay``'s short path.

``y[k] = [steer rad, gyro rad/s]`` are the tick's readings as it gives them to the predictor
(``y_steer_rad``, ``y_gyro_radps`` of the command); ``C`` the gains file's ``output_matrix``
(the controller's ``C``).

Python 3.5, standard library only.
"""
from ev3bike.errors import ConfigError
from ev3bike.onboard.laws import lqr_delay
from ev3bike.onboard.schedule import at_speed

KEYS = (("K_u", "history"), ("Bd_prev", "history_columns"), ("M", "4x2"))
#: The command takes this tick's readings (the tick converts them before the command, not after the write).
READS_NOW = True

controller_loop = lqr_delay.controller_loop      # the state feedback K, K_u: the loader's check is the same
predictor_at = lqr_delay.predictor_at            # the predictor is lqr_delay's
update = lqr_delay.update


def past_duties(entry):
    """One: the previous tick's duty."""
    return 1


def check_entry(entry, previous, key, source):
    """One past duty only: ``K_u`` a number and ``Bd_prev`` one column of 4."""
    if isinstance(entry.K_u, list) or isinstance(entry.Bd_prev[0], list):
        raise ConfigError(key + ".K_u", "lqr_current takes one past duty (K_u a number, Bd_prev 4 numbers)", source)


def command_at(ctl, schedule, speed_mps):
    """``-(K - K M C)``, ``-K M`` and ``-K_u`` at ``speed_mps``, unpacked for the tick."""
    if ctl.C is None:
        raise ValueError("lqr_current needs the controller's output_matrix (SteerController(output_matrix=C))")
    k, ku, m = at_speed(schedule, speed_mps, ("K", "K_u", "M"))
    ky0 = k[0] * m[0][0] + k[1] * m[1][0] + k[2] * m[2][0] + k[3] * m[3][0]
    ky1 = k[0] * m[0][1] + k[1] * m[1][1] + k[2] * m[2][1] + k[3] * m[3][1]
    c0, c1 = ctl.C
    ctl.K = list(k)
    ctl.neg_k = (ky0 * c0[0] + ky1 * c1[0] - k[0], ky0 * c0[1] + ky1 * c1[1] - k[1],
                 ky0 * c0[2] + ky1 * c1[2] - k[2], ky0 * c0[3] + ky1 * c1[3] - k[3])
    ctl.neg_ky = (-ky0, -ky1)
    ctl.neg_ku = -ku


def command(ctl, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
    """``(u, steer_pct, cut)`` from the prediction ``x`` and this tick's readings (module docstring)."""
    k0, k1, k2, k3 = ctl.neg_k
    m0, m1 = ctl.neg_ky
    u = (k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + m0 * y_steer_rad + m1 * y_gyro_radps
         + ctl.neg_ku * ctl.u_prev + excitation)
    # the clip, the cut and the rounding are lqr_delay.command's, written out rather than called: this runs
    # every tick on the brick, and a function call there costs more than these lines (benchmarks/cpu.py)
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
