"""Eigenvalues against speed, open and closed loop, as a PNG (like Meijaard et al. 2007, Fig. 3).

Top: the open-loop eigenvalues of ``A(v)`` (real parts solid, imaginary parts
dotted): where the real parts are above zero the bike falls by itself. Bottom:
the closed loop of the lqrd design at each speed, its discrete eigenvalues
``z`` of ``Ad - Bd K`` mapped to continuous ones by ``s = log(z) / Ts``, with the
scheduled speeds marked. The real axis is symmetric-log: the lqrd loop has a
pole near ``z = 0.016`` (``s`` about -416 1/s) next to poles of a few 1/s.
"""
import numpy as np

from ev3bike.design.kalman import c2d_zoh
from ev3bike.design.lqr import lqrd
from ev3bike.errors import UserError


def eigenvalue_curves(schedule, speeds, state_space=None):
    """Open-loop ``eig(A(v))`` (1/s) and closed-loop ``log(eig(Ad - Bd K))/Ts`` (1/s) on a speed grid.

    Returns ``(open_loop, closed_loop)``, arrays of shape ``(len(speeds), 4)``
    of complex numbers, each row sorted by real part.
    """
    if state_space is None:
        from ev3bike.physics import state_space
    p, s = schedule.params, schedule.settings
    ol, cl = [], []
    for v in speeds:
        ss = state_space(p, float(v))
        B = np.asarray(ss.B, dtype=float).reshape(-1, 1)
        K, _, _ = lqrd(ss.A, B, s.Q, s.R, s.sample_time_s)
        Ad, Bd = c2d_zoh(ss.A, B, s.sample_time_s)
        z = np.linalg.eigvals(Ad - Bd @ K).astype(complex)
        ol.append(np.sort_complex(np.linalg.eigvals(ss.A)))
        cl.append(np.sort_complex(np.log(z) / s.sample_time_s))
    return np.array(ol), np.array(cl)


def plot_eigenvalues(schedule, path, speeds=None, state_space=None):
    """Draw the figure into ``path`` (PNG); returns the speed grid used.

    The default grid runs from near 0 to 1.5 times the highest scheduled speed
    (at least 1 m/s), so the plot shows where the schedule sits in the bike's
    open-loop behaviour.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scheduled = np.array(schedule.speeds)
    if speeds is None:
        top = max(1.0, 1.5 * scheduled.max())
        speeds = np.linspace(0.01, top, 50)
    speeds = np.asarray(speeds, dtype=float)
    ol, cl = eigenvalue_curves(schedule, speeds, state_space)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for i in range(ol.shape[1]):
        ax1.plot(speeds, ol[:, i].real, "k.", markersize=2.5, label="Re, open loop" if i == 0 else None)
        ax1.plot(speeds, np.abs(ol[:, i].imag), ".", color="0.6", markersize=1.5,
                 label="|Im|, open loop" if i == 0 else None)
        ax2.plot(speeds, cl[:, i].real, "b.", markersize=2.5,
                 label="Re, closed loop (lqrd at each speed)" if i == 0 else None)
    for d in schedule.designs:
        s = d.closed_loop_eig_ct
        ax2.plot([d.speed_mps] * len(s), s.real, "ro", markersize=5, fillstyle="none",
                 label="scheduled speeds" if d is schedule.designs[0] else None)
    for ax in (ax1, ax2):
        ax.axhline(0.0, color="k", linewidth=0.8)
        for v in scheduled:
            ax.axvline(v, color="r", linewidth=0.5, alpha=0.4)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax1.set_ylabel("eigenvalue of A(v) (1/s)")
    ax1.set_title("%s: open loop (real parts > 0: the bike falls)" % schedule.params.name)
    ax2.set_yscale("symlog", linthresh=10.0)
    ax2.set_ylabel("Re log(z)/Ts (1/s, symlog)")
    ax2.set_xlabel("forward speed v (m/s)")
    ax2.set_title("closed loop, lqrd with Ts = %g s" % schedule.settings.sample_time_s)
    fig.tight_layout()
    from ev3bike.outputs import atomic_path
    try:
        with atomic_path(path, "--plot") as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        plt.close(fig)
    return speeds
