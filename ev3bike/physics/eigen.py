"""Eigenvalues against speed, and the weave and capsize speeds (Meijaard et al. 2007, section 5).

The uncontrolled bicycle is self-stable between the *weave speed*, where the
real part of the oscillating weave pair crosses zero, and the *capsize speed*,
where the real capsize eigenvalue does (benchmark: 4.29 and 6.02 m/s).
"""
import numpy as np
from scipy.optimize import brentq

from .statespace import speed_polynomial


def eigenvalues(params, speeds, poly=None):
    """Eigenvalues of ``A(V)`` for each speed, each row sorted by real part: ``(len(speeds), 4)`` complex."""
    poly = poly if poly is not None else speed_polynomial(params)
    rows = [np.linalg.eigvals(poly.A(v)) for v in np.atleast_1d(speeds)]
    return np.array([sorted(r, key=lambda z: (z.real, z.imag)) for r in rows])


def _weave_real_part(poly, v):
    eig = np.linalg.eigvals(poly.A(v))
    oscillating = eig[np.abs(eig.imag) > 1e-9]
    if oscillating.size == 0:
        raise ValueError("no oscillating (weave) mode at %g m/s" % v)
    return float(oscillating.real.max())


def _capsize_eigenvalue(poly, v):
    eig = np.linalg.eigvals(poly.A(v))
    real = eig[np.abs(eig.imag) <= 1e-9].real
    # The capsize mode is the real eigenvalue closest to zero (the castering mode is far left).
    return float(real[np.argmin(np.abs(real))])


def weave_speed(params, low, high, xtol=1e-14):
    """Speed in ``[low, high]`` where the weave pair's real part crosses zero (``brentq``)."""
    poly = speed_polynomial(params)
    return brentq(lambda v: _weave_real_part(poly, v), low, high, xtol=xtol, rtol=4 * np.finfo(float).eps)


def capsize_speed(params, low, high, xtol=1e-14):
    """Speed in ``[low, high]`` where the capsize eigenvalue crosses zero (``brentq``)."""
    poly = speed_polynomial(params)
    return brentq(lambda v: _capsize_eigenvalue(poly, v), low, high, xtol=xtol, rtol=4 * np.finfo(float).eps)


def self_stable_speeds(params, high=10.0, n=400):
    """``(weave, capsize)``: the speeds in ``(0, high]`` m/s where the weave pair's real part and the
    capsize eigenvalue cross zero going up in speed; None for a crossing the range does not hold.

    A grid of ``n`` speeds brackets each sign change, :func:`weave_speed` and
    :func:`capsize_speed` refine it (benchmark: 4.29 and 6.02 m/s, Meijaard 2007 Table 2).
    """
    poly = speed_polynomial(params)
    grid = np.linspace(high / n, high, n)

    def crossing(f, refine):
        values = []
        for v in grid:
            try:
                values.append(f(poly, v))
            except ValueError:          # no weave pair at this speed
                values.append(np.nan)
        for i in range(len(grid) - 1):
            a, b = values[i], values[i + 1]
            if np.isfinite(a) and np.isfinite(b) and (a > 0) != (b > 0):
                return float(refine(params, grid[i], grid[i + 1]))
        return None

    return crossing(_weave_real_part, weave_speed), crossing(_capsize_eigenvalue, capsize_speed)


def plot_eigenvalues_vs_speed(params, path=None, high=10.0, n=200):
    """Real (solid) and imaginary (dotted) parts of the eigenvalues of ``A(V)`` against speed, the
    weave and capsize speeds marked (as Meijaard et al. 2007, Fig. 3). Returns the matplotlib figure;
    with ``path`` also writes it there (PNG)."""
    import matplotlib
    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    speeds = np.linspace(0.0, high, n)
    eig = eigenvalues(params, speeds)
    fig, ax = plt.subplots(figsize=(8, 5))
    for j in range(eig.shape[1]):
        ax.plot(speeds, eig[:, j].real, "k-", lw=1.2, label="real part" if j == 0 else None)
        ax.plot(speeds, eig[:, j].imag, "b:", lw=1.0, label="imaginary part" if j == 0 else None)
    weave, capsize = self_stable_speeds(params, high)
    for v, name in ((weave, "weave"), (capsize, "capsize")):
        if v is not None:
            ax.axvline(v, color="r", lw=0.8, ls="--")
            ax.annotate("%s %.2f m/s" % (name, v), (v, ax.get_ylim()[1]), rotation=90, va="top", ha="right",
                        fontsize=8, color="r")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xlabel("forward speed V (m/s)")
    ax.set_ylabel("eigenvalues of A(V) (1/s)")
    ax.set_title("%s: eigenvalues against speed (open loop)" % params.name)
    ax.set_ylim(max(ax.get_ylim()[0], -20), min(ax.get_ylim()[1], 20))
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    if path is not None:
        from ev3bike.outputs import atomic_path
        try:
            with atomic_path(path, "--plot") as tmp:      # docs/outputs.md: never half a file
                fig.savefig(tmp, dpi=90, format="png")
        finally:
            plt.close(fig)
    return fig
