"""The stability of a gains file's loops, in pure Python (the brick has no numpy).

:func:`check_stability` runs, for every schedule entry, the Schur-Cohn test of the
characteristic polynomial (Faddeev-LeVerrier) of its controller loop
(the law's ``controller_loop``: ``Ad - Bd K`` for ``lqr``; with past duties in the law,
the loop over ``[x; u[k-1..k-h]]``) and of
``Ad - L C``, from the file's own matrices; :mod:`ev3bike.onboard.gains` calls it
before any motor moves.

Python 3.5, standard library only.
"""
from itertools import chain
from math import isfinite
from operator import mul

from ev3bike.errors import ConfigError
from ev3bike.onboard.laws import law_of


#: What a refused unstable gain tells the user to do: the key is the gains file's own (``ev3bike design --force``
#: writes it), named in full so that it is not taken for an option of the design tool.
FORCED_HINT = "to ride it anyway, set provenance.forced: true in the file (what ev3bike design --force writes)"


def _matmul(a, b):
    # each entry the sum of a row's products with a column, k = 0, 1, ... in order (sum of a map: the
    # same sums as of a list of the products, without a bytecode loop or two subscripts per product;
    # this runs on the brick at every load)
    columns = list(zip(*b))
    return [[sum(map(mul, row, column)) for column in columns] for row in a]


def charpoly(a):
    """Coefficients ``[1, c1, ..., cn]`` of ``det(z I - A) = z^n + c1 z^(n-1) + ... + cn``.

    Faddeev-LeVerrier: ``M_0 = 0``, ``c_0 = 1``; for k = 1..n:
    ``M_k = A M_(k-1) + c_(k-1) I``, ``c_k = -trace(A M_k) / k``
    (e.g. Gantmacher, The Theory of Matrices, vol. 1, ch. IV sec. 4).
    """
    n = len(a)
    coeffs = [1.0]
    am = [[0.0] * n for _ in range(n)]               # A M_0
    first = 1
    if n > 1 and all(map(isfinite, chain.from_iterable(a))):
        # A M_1 = A (M_1 = c_0 I = I) without the product: each of its sums is 0 + one a * 1.0 and a * 0.0
        # terms, which add nothing but a zero's sign (the sum starts at 0: +0.0), so the entries are a + 0.0
        # to the bit; a non-finite a takes the product (inf * 0.0 is nan)
        am = [[x + 0.0 for x in row] for row in a]
        coeffs.append(-sum(am[i][i] for i in range(n)) / 1)
        first = 2
    for k in range(first, n + 1):
        # M_k = A M_(k-1) + c_(k-1) I; off the diagonal am's own floats: sums from 0, never -0.0, so the
        # same as am + 0.0
        m = [row[:] for row in am]
        for i in range(n):
            m[i][i] = am[i][i] + coeffs[-1]
        if k < n:
            # A M_k: its trace gives c_k, and it is the next step's A M_(k-1) (one product a step, not two)
            am = _matmul(a, m)
            coeffs.append(-sum(am[i][i] for i in range(n)) / k)
        else:
            # the last step needs only the trace: the diagonal's sums, each as the whole product makes it
            coeffs.append(-sum(sum(map(mul, a[i], [row[i] for row in m])) for i in range(n)) / k)
    return coeffs


def schur_stable(coeffs):
    """True when every root of ``coeffs[0] z^n + ... + coeffs[n]`` has ``|z| < 1``.

    Schur-Cohn (the recursion behind Jury's table): with ``p`` of degree n,
    leading coefficient ``a_n`` and constant ``a_0``, every root is inside the
    unit circle iff ``|a_0| < |a_n|`` and the same holds for the degree n-1
    polynomial ``(a_n p(z) - a_0 z^n p(1/z)) / z`` (Schur 1917; Jury, Theory
    and Application of the z-Transform Method, 1964, sec. 3.1).
    """
    p = [float(c) for c in reversed(coeffs)]        # p[i] multiplies z^i
    while len(p) > 1:
        lead, const = p[-1], p[0]
        if not abs(const) < abs(lead):
            return False
        k = const / lead
        n = len(p) - 1
        p = [p[j + 1] - k * p[n - 1 - j] for j in range(n)]
    return True


def _loop_matrices(law, entry, output_matrix):
    """The controller loop (the law's own, ``law.controller_loop``) and ``Ad - L C`` of one entry, as lists."""
    ad, l, c = entry.Ad, entry.L, output_matrix
    what, controller = law.controller_loop(entry)
    predictor = [[ad[i][j] - (l[i][0] * c[0][j] + l[i][1] * c[1][j]) for j in range(4)] for i in range(4)]
    return what, controller, predictor


def _poly_text(coeffs):
    n = len(coeffs) - 1
    terms = ["z^%d" % n]
    for i, c in enumerate(coeffs[1:], 1):
        p = n - i
        terms.append(" %+.4g z^%d" % (c, p) if p > 1 else (" %+.4g z" % c if p == 1 else " %+.4g" % c))
    return "".join(terms)


def check_stability(schedule, output_matrix, forced, source):
    """Refuse (or, forced, warn about) an entry whose controller or predictor loop is not stable; return warnings."""
    warnings = []
    law = law_of(schedule)
    for i, entry in enumerate(schedule):
        loop, controller, predictor = _loop_matrices(law, entry, output_matrix)
        for name, what, matrix in (("K", loop, controller), ("L", "Ad - L C", predictor)):
            coeffs = charpoly(matrix)
            if schur_stable(coeffs):
                continue
            key = "schedule[%d].%s" % (i, name)
            problem = ("does not stabilise the model at %g m/s: %s has an eigenvalue on or outside the "
                       "unit circle (Schur-Cohn test of det(zI - (%s)) = %s)" % (
                           entry.speed_mps, what, what, _poly_text(coeffs)))
            if not forced:
                raise ConfigError(key, problem + "; " + FORCED_HINT, source)
            warnings.append("%s %s (forced)" % (key, problem))
    return warnings
