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
