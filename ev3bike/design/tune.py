"""The current-estimate law's own numbers tuned for the issue's goals' loops (``ev3bike design --tune``).

A Riccati design (:func:`ev3bike.design.schedule.design_at`) is optimal for one quadratic cost on one
model; the goals ask one law to hold a long hidden delay, a weak and a strong motor and the brick's
latencies at once, which no Riccati weights reach (docs/design.md, "Session 7", "Session 8"). Here the
law's numbers themselves are free at each scheduled speed (a fixed-structure search): from the Riccati
design ``d0`` of the parameters' ``design.tuned_design`` weights, the relative changes ``theta``

    K = K0 (1 + theta[0:4]),  K_u = K_u0 (1 + theta[4]),  L = L0 (1 + theta[5:13]),  M = M0 (1 + theta[13:21])

(element-wise; :func:`perturbed`; the predictor's model ``Ad, Bd, Bd_prev`` stays the design's). For
each loop ``(g, t)`` of ``loops`` (the true plant with the motor at ``g`` times the model's torque per
duty and the duty acting ``t`` after the sensors are read, closed by the brick's law:
:func:`ev3bike.design.envelope.loop_on`), ``rho(g, t)`` is the largest ``|eig|``. The search solves the
epigraph form (:func:`epigraph_round`)

    min  r   over (theta, r)
    s.t. |eig_i(loop(g, t))| <= r   for the 4 largest moduli of every loop (and half-way, below)
         s2 <= S2, s9 <= S9         the Gaussian sign-change shares at the brick's latency and 9 ms (S2 = S9 by default)
         lean2 <= c lean_thesis     the lean RMS at the brick's latency, c x the thesis design's there
                                    (``lean_goal``: at the brick's latency and 9 ms, c x the thesis's at 0 ms)
         E(t_tr) <= E_max           the duty's sqrt(sum u^2 Ts) from a 1-deg lean in the t_tr loop
         u_rms(t_rms) <= U_max      the duty's RMS under the simulated bike's noise in the t_rms loop

by SLSQP (D. Kraft, *A software package for sequential quadratic programming*, DFVLR-FB 88-28, 1988;
scipy's) with the constraints' exact gradient (:mod:`ev3bike.design.sensitivity`: one evaluation a step,
where finite differences take 22). The noise figures are :func:`ev3bike.design.envelope.noise_figures`'
(discrete Lyapunov; the sign share ``arccos(rho_1) / pi``, Kedem 1994 eq. 1.7); the transient energy is
``z0' P z0 Ts`` with ``P = T' P T + c' c`` (discrete Lyapunov, ``c`` the duty's row of the loop ``T``).
The max of eigenvalue moduli is not smooth where two modes cross; bounding each of the largest few keeps
the constraints continuous there.

The bounds on the long-delay loop's duty (the transient and the noise-driven RMS) are infinite while that
loop is unstable, which gives SLSQP no slope; an entry whose start has them infinite is first tuned without
them (the loops, the sign shares and the lean only: that makes the long-delay loop stable), then with them
(:func:`tune_entry`); a round that ends a little outside a bound gets one more from there. A start whose
penalised criterion :meth:`LoopsCriterion.__call__` is 10 or more (10 + the largest ``|eig|`` when the loop at
the brick's latency or 9 ms is unstable; 5 x 10 for each long-delay bound while that loop is unstable: lego's
Riccati start is at ~101) gets a Nelder-Mead round first on it (scipy, adaptive; J. A. Nelder and R. Mead,
*Comput. J.* 7, 1965). An entry that still breaks a bound is searched again from its own Riccati design
(``theta = 0``), and the better of the two kept.

The schedule (:func:`tune_schedule`) is tuned from the riding speed outward: the riding speed from
``theta = 0`` (from nothing but the parameters), each next entry from its inner neighbour's law numbers, with
the loops half-way to it bounded too (the brick interpolates the two laws' numbers there,
``onboard.schedule.at_speed``: entries tuned one by one can each be stable and their mix not). Each entry's
search needs only its neighbour's numbers, so a file's entries can be searched again one by one from the file
itself: its drift check (:func:`retuned`) costs one sweep. ``polish`` more sweeps (0 for lego) start each entry
from its own last numbers, stopping when one moves no number by more than :data:`POLISH_RTOL`.

With ``design.tuned_design.sheets`` the file is a law scheduled on the brick's measured steer latency
(``lqr_current_by_latency``, :func:`sheets_schedule`): one sheet of entries per measured latency, the tuned one
(at the brick's ``design.latency_s``) searched as above, the others Riccati current-estimate designs
(:func:`sheet_settings`); the brick blends the sheets' formed constants on its measured latency, and the tool
checks the whole loop at every measured latency 0-9.5 ms with that blend (:func:`latency_checks`).

Everything here is deterministic: SLSQP and Nelder-Mead from a given start do the same floats on every
run on one machine (the BLAS may change the last digits across machines).
"""
import copy
import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
import scipy.optimize

from ev3bike.design import envelope, shaping
from ev3bike.design.schedule import (LAW_FIELDS, DesignSettings, Schedule, StabilityCheck, bike_plant,
                                     default_speeds, design_at, observer_loop)
from ev3bike.errors import UserError

#: the issue's top latency, where the sign share is bounded besides the brick's own (0-9 ms)
CHATTER_S = 0.009
#: eigenvalue moduli per loop that the epigraph round bounds (the largest few: when the largest of one loop
#: changes from one mode to another, the bound still holds on both)
EPIGRAPH_EIGS = 4
#: a polish sweep that moves no law number by more than this (relative to its size) is a fixed point
POLISH_RTOL = 1e-6


@dataclass(frozen=True)
class TuneSettings:
    """The search's settings: the parameters' ``design.tuned_design`` (docs/design.md, "Tuning")."""
    loops: tuple                    # ((motor gain, true delay s), ...)
    sign_share_max: tuple           # Gaussian sign-change share allowed (at the brick's latency, at 9 ms)
    lean_cap: float                 # the lean RMS allowed at the brick's latency, x the thesis design's there
    transient: tuple = None         # (delay s, cap): sqrt(sum u^2 Ts) from a 1-deg lean in that loop
    duty_rms: tuple = None          # (delay s, cap): the duty's RMS fraction under the noise in that loop
    iterations: int = 300           # SLSQP iterations per round
    below_mps: float = 0.0          # entries below this speed keep the Riccati design
    polish: int = 1                 # sweeps after the first, each entry from its own last theta
    lean_goal: bool = False         # the lean bounded at the brick's latency and 9 ms, x the thesis's at 0 ms
    sheets: tuple = None            # ((measured latency s, "tuned" or a Riccati design latency s), ...): the parser's
                                    # (physics.params: absent, one tuned at the brick's latency); None: for
                                    # tune_schedule alone (benchmarks/design_box.py)

    @classmethod
    def from_params(cls, params):
        """The settings of ``params.design.tuned_design``; :class:`UserError` naming the section if it is absent."""
        t = getattr(params.design, "tuned_design", None)
        if not t:
            raise UserError("%s has no design.tuned_design section: --tune needs its start weights and the "
                            "search's loops and bounds (docs/design.md, \"Tuning\")" % params.source)
        return cls(loops=tuple(tuple(x) for x in t["loops"]), sign_share_max=tuple(t["sign_share_max"]),
                   lean_cap=t["lean_cap"], transient=t.get("transient"), duty_rms=t.get("duty_rms"),
                   iterations=t["iterations"], below_mps=t["below_mps"], polish=t["polish"],
                   lean_goal=t["lean_goal"], sheets=tuple(tuple(x) for x in t["sheets"]))


def n_theta(d0):
    """How many numbers :func:`perturbed` moves for ``d0``: ``K`` (4), ``K_u`` (one per past duty), ``L`` (8),
    ``M`` (8) for the current estimate, and ``K_f``, the pole and the zero for a duty filter (``lqr_shaped``;
    13 for ``lqr_delay`` with one past duty)."""
    return (4 + np.atleast_1d(d0.K_u).size + 8 + (8 if getattr(d0, "M", None) is not None else 0)
            + (3 if getattr(d0, "duty_filter", None) is not None else 0))


def perturbed(d0, theta):
    """The design ``d0`` with its law's numbers changed by the relative amounts ``theta`` (module docstring;
    ``theta[4:4+h]`` scale the ``h`` gains on past duties, and for the current estimate the last 8 its ``M``)."""
    d = copy.copy(d0)
    h = np.atleast_1d(d0.K_u).size
    d.K = d0.K * (1.0 + theta[:4]).reshape(1, 4)
    d.K_u = np.atleast_1d(d0.K_u) * (1.0 + theta[4:4 + h])
    d.L = d0.L * (1.0 + theta[4 + h:12 + h]).reshape(4, 2)
    if getattr(d0, "M", None) is not None:
        d.M = d0.M * (1.0 + theta[12 + h:20 + h]).reshape(4, 2)
    nf = 0
    if getattr(d0, "duty_filter", None) is not None:
        # K_f, the pole and the zero moved by theta itself (K_f is 0 for the identity filter); the pole kept
        # in [0, 0.95], the zero in [-1, 0.95]
        pole0, cf0, df0 = d0.duty_filter
        zero0 = pole0 - cf0 / df0
        d.K_f = float(d0.K_f + theta[20 + h])
        d.duty_filter = shaping.filter_coefficients(float(np.clip(pole0 + theta[21 + h], 0.0, 0.95)),
                                                    float(np.clip(zero0 + theta[22 + h], -1.0, 0.95)))
        nf = 1
    # the state feedback on z = [x; u[k-1..k-h]; f]: x+ = Ad x + Bd u + Bd_prev p, p_1+ = u, p_(i+1)+ = p_i,
    # with a duty filter u = cf f + df v, v = -K x - K_u p - K_f f, f+ = pole f + v
    Bd, Bp = d.Bd.reshape(4, 1), np.asarray(d.Bd_prev).reshape(4, h)
    v_row = np.hstack([-d.K, -d.K_u.reshape(1, h), -np.full((1, nf), d.K_f if nf else 0.0)])
    u_row = v_row.copy()
    F = np.zeros((4 + h + nf, 4 + h + nf))
    if nf:
        pole, cf, df = d.duty_filter
        u_row = df * v_row
        u_row[0, -1] += cf
        F[-1] = v_row[0]
        F[-1, -1] += pole
    F[:4, :4], F[:4, 4:4 + h] = d.Ad, Bp
    F[:4] += Bd @ u_row
    F[4] = u_row[0]
    for i in range(1, h):
        F[4 + i, 3 + i] = 1.0
    d.closed_loop_eig = np.linalg.eigvals(F)
    d.estimator_eig = np.linalg.eigvals(d.Ad - d.L @ d.C)
    return d


def thetas_of(d0, entry):
    """The ``theta`` with ``perturbed(d0, theta)`` the current-estimate law of ``entry`` (a gains file's
    schedule entry, ``onboard.gains``: ``K, K_u, L, M``): the inverse of :func:`perturbed`, element by element."""
    return np.r_[np.asarray(entry.K, dtype=float).ravel() / d0.K.ravel(),
                 np.atleast_1d(np.asarray(entry.K_u, dtype=float)) / np.atleast_1d(d0.K_u),
                 (np.asarray(entry.L, dtype=float) / d0.L).ravel(),
                 (np.asarray(entry.M, dtype=float) / d0.M).ravel()] - 1.0


def as_written(d0, entry):
    """``d0`` with the current-estimate law of ``entry`` (a gains file's schedule entry: ``K, K_u, L, M``) as
    written, its model ``d0``'s; its eigenvalues are still ``d0``'s (``perturbed(as_written(d0, e), 0)`` forms them
    from the written numbers, exactly: each is multiplied by 1.0)."""
    return replace(d0, K=np.asarray(entry.K, dtype=float).reshape(1, 4),
                   K_u=np.atleast_1d(np.asarray(entry.K_u, dtype=float)),
                   L=np.asarray(entry.L, dtype=float).reshape(4, 2), M=np.asarray(entry.M, dtype=float).reshape(4, 2))


def lean_cap_rad(p, speed_mps, W, V, factor=1.2, reference_s=None):
    """``factor`` x the thesis design's lean RMS at the latency ``reference_s`` (default the brick's,
    ``design.latency_s``), rad. The issue's lean goal is at every latency 0-9 ms at most 1.2 x the thesis gains'
    at zero latency (``reference_s`` 0)."""
    from ev3bike.physics import state_space
    reference_s = p.design.latency_s if reference_s is None else reference_s
    thesis = design_at(state_space(p, speed_mps), DesignSettings.from_params(p, thesis=True), speed_mps)
    return factor * envelope.noise_figures(thesis, W, V, latency_s=reference_s).lean_rms_rad


def chatter(design, W, V, brick_s, plants=None):
    """``(figures at the brick's latency brick_s, at 9 ms)`` (:class:`envelope.NoiseFigures`, None when
    unstable); ``plants``: the true plants sampled at those latencies, by latency (else sampled here)."""
    if plants is None:
        return tuple(envelope.noise_figures(design, W, V, latency_s=t) for t in (brick_s, CHATTER_S))
    return tuple(envelope.noise_figures(design, W, V, plant=plants[t]) for t in (brick_s, CHATTER_S))


class LoopsCriterion:
    """The search's figures at one speed: the largest ``|eig|`` over ``loops``, the chatter and the bounds.

    With :meth:`beside` also over the same loops half-way to a neighbouring entry already tuned, with the
    brick's interpolated numbers (the two laws mixed half and half, as ``onboard.schedule.at_speed`` does
    there) on the true plant of that speed: entries tuned one by one can each be stable and their mix not."""

    def __init__(self, p, speed_mps, loops, sign_max, lean_cap=1.2, brick_s=None, lean_goal=False):
        from ev3bike.physics import state_space
        self.p = p
        self.brick_s = p.design.latency_s if brick_s is None else brick_s
        self.ss, self.speed, self.loops = state_space(p, speed_mps), speed_mps, loops
        # the sign share allowed at the brick's latency and at 9 ms (one number: both)
        self.sign_max = tuple(np.broadcast_to(np.asarray(sign_max, dtype=float), (2,)).tolist())
        self.W, self.V = envelope.simulated_bike_noise(p)
        # lean_goal: the issue's own lean goal, at 9 ms too and against the thesis at 0 ms
        self.lean_at_9 = bool(lean_goal)
        self.cap = lean_cap_rad(p, speed_mps, self.W, self.V, lean_cap, 0.0 if lean_goal else self.brick_s)
        self.plants = None
        self.neighbour = None
        self.transient = None       # (delay s, cap)
        self.long_duty = None       # (delay s, cap)

    def long_duty_rms(self, d):
        """The duty's RMS under the simulated bike's noise in the loop at the ``long_duty`` delay (infinite when
        that loop is unstable): a noise-driven duty that saturates there is a weaker motor on top of the delay."""
        f = envelope.noise_figures(d, self.W, self.V, plant=self.plants[self.long_duty[0]])
        return float("inf") if f is None else f.duty_rms

    def transient_energy(self, d):
        """``sqrt(sum u[k]^2 Ts)`` of the loop at the ``transient`` delay from a 1-deg lean, the estimate at 0
        (the kickstand's release, as the linear loop sees it): ``z0' P z0 Ts`` with ``P = T' P T + c' c``
        (discrete Lyapunov; ``c`` the duty's row). Infinite when that loop is unstable."""
        t = self.transient[0]
        T, _ = envelope.loop_on(d, self.plants[t])
        if np.max(np.abs(np.linalg.eigvals(T))) >= 1.0:
            return float("inf")
        z0 = np.zeros(T.shape[0])
        z0[0] = np.radians(1.0)
        P = scipy.linalg.solve_discrete_lyapunov(T.T, np.outer(T[4], T[4]))
        return float(np.sqrt(max(0.0, z0 @ P @ z0) * d.sample_time_s))

    def sample(self, design):
        """Sample the true plants once (they depend on the bike, not on the law)."""
        delays = (set(t for _, t in self.loops) | {self.brick_s, CHATTER_S}
                  | ({self.transient[0]} if self.transient else set())
                  | ({self.long_duty[0]} if self.long_duty else set()))
        self.plants = {t: envelope.true_plant(design, 1.0, t) for t in delays}

    def beside(self, tuned):
        """Also bound the loops half-way between this entry and the ``tuned`` design of a neighbouring speed."""
        from ev3bike.physics import state_space
        v = 0.5 * (self.speed + tuned.speed_mps)
        ss = state_space(self.p, v)
        mid = replace(tuned, A=np.asarray(ss.A, dtype=float), B=np.asarray(ss.B, dtype=float).reshape(-1, 1))
        delays = set(t for _, t in self.loops)
        self.neighbour = (tuned, {t: envelope.true_plant(mid, 1.0, t) for t in delays})

    def n_moduli(self):
        """How many of the epigraph's constraints are moduli: :data:`EPIGRAPH_EIGS` of each loop, and of each loop
        half-way (:meth:`beside`); they come first."""
        return EPIGRAPH_EIGS * len(self.loops) * (1 if self.neighbour is None else 2)

    def n_bounds(self):
        """How many of the epigraph's constraints follow the moduli: the two sign shares, the lean (and at 9 ms with
        ``lean_goal``), the transient and the long-delay duty where bounded."""
        return 3 + self.lean_at_9 + (self.transient is not None) + (self.long_duty is not None)

    def moduli(self, d, count=1):
        """The ``count`` largest ``|eig|`` of each loop (and of each loop half-way, :meth:`beside`), in order."""
        def top(design, plants):
            out = []
            for g, t in self.loops:
                Ad, Bd, Bp = plants[t]
                e = np.abs(np.linalg.eigvals(envelope.loop_on(design, (Ad, g * Bd, g * Bp))[0]))
                out.append(np.sort(e)[::-1][:count])
            return out
        mods = top(d, self.plants)
        if self.neighbour is not None:
            tuned, plants = self.neighbour
            mods += top(mixed(d, tuned), plants)
        return mods

    def parts(self, d):
        """``(|eig| per loop, figures at the brick's latency, at 9 ms)``."""
        rhos = [float(m[0]) for m in self.moduli(d)]
        f2, f9 = chatter(d, self.W, self.V, self.brick_s, self.plants)
        return np.array(rhos), f2, f9

    def __call__(self, d):
        """The penalised criterion: the largest ``|eig|`` plus 5 x what the bounds are exceeded by (relative for
        the lean and the long-delay duty); 10 + that when the loop is unstable at the brick's latency or 9 ms."""
        rhos, f2, f9 = self.parts(d)
        if f2 is None or f9 is None:
            return 10.0 + float(rhos.max())
        over = (max(0.0, f2.sign_change_share - self.sign_max[0]) + max(0.0, f9.sign_change_share - self.sign_max[1])
                + max(0.0, f2.lean_rms_rad / self.cap - 1.0))
        if self.lean_at_9:
            over += max(0.0, f9.lean_rms_rad / self.cap - 1.0)
        if self.transient is not None:
            over += min(10.0, max(0.0, self.transient_energy(d) / self.transient[1] - 1.0))
        if self.long_duty is not None:
            over += min(10.0, max(0.0, self.long_duty_rms(d) / self.long_duty[1] - 1.0))
        return float(rhos.max()) + 5.0 * over


def epigraph_round(crit, make, x, iterations, d0=None):
    """One SLSQP round of the epigraph form (module docstring) from ``x``: ``min r`` over ``(x, r)`` with the
    largest moduli of every loop ``<= r`` and the chatter, lean and long-delay bounds as constraints.
    With ``d0`` (``make`` is then ``perturbed(d0, .)`` of a current-estimate law) the constraints' exact gradient
    (:func:`ev3bike.design.sensitivity.constraints`), else finite differences (any ``make``: the Riccati weights,
    a duty filter). Returns the new ``x`` (the start if SLSQP ends worse on the penalised criterion)."""
    if d0 is not None:
        return _epigraph_exact(crit, make, d0, x, iterations)
    cache = {}

    def parts(xt):
        key = xt[:-1].tobytes()
        if key not in cache:
            try:
                d = make(xt[:-1])
            except UserError:
                cache[key] = None
            else:
                mods = np.concatenate(crit.moduli(d, EPIGRAPH_EIGS))
                f2, f9 = chatter(d, crit.W, crit.V, crit.brick_s, crit.plants)
                if f2 is not None:
                    f2 = (f2, [] if crit.transient is None else [crit.transient_energy(d) / crit.transient[1]],
                          [] if crit.long_duty is None else [crit.long_duty_rms(d) / crit.long_duty[1]])
                cache[key] = (mods, f2, f9)
        return cache[key]

    n_cons = crit.n_moduli() + crit.n_bounds()

    def cons(xt):
        got = parts(xt)
        if got is None:
            return -np.ones(n_cons)
        mods, f2, f9 = got
        if f2 is None or f9 is None:
            chat = [-1.0] * crit.n_bounds()
        else:
            f2, a, b = f2
            chat = ([crit.sign_max[0] - f2.sign_change_share, crit.sign_max[1] - f9.sign_change_share,
                     1.0 - f2.lean_rms_rad / crit.cap] + ([1.0 - f9.lean_rms_rad / crit.cap] if crit.lean_at_9 else [])
                    + [1.0 - min(r, 10.0) for r in a + b])
        return np.r_[xt[-1] - mods, 10.0 * np.array(chat)]

    start = parts(np.r_[x, 0.0])
    t0 = 2.0 if start is None else float(start[0].max())
    res = scipy.optimize.minimize(lambda xt: xt[-1], np.r_[x, t0], method="SLSQP",
                                  constraints=[dict(type="ineq", fun=cons)],
                                  options=dict(maxiter=iterations, ftol=1e-9, eps=1e-6))
    return res.x[:-1] if penalised(crit, make, res.x[:-1]) <= penalised(crit, make, x) else x


def _epigraph_exact(crit, make, d0, x, iterations):
    """:func:`epigraph_round` with the constraints' exact Jacobian (one evaluation per SLSQP step, not one per number)."""
    n_mods = crit.n_moduli()
    from ev3bike.design.sensitivity import constraints
    last = {}

    def both(xt):
        key = xt[:-1].tobytes()
        if key not in last:
            last.clear()
            last[key] = constraints(crit, d0, xt[:-1])
        return last[key]

    def cons(xt):
        values = both(xt)[0].copy()
        values[:n_mods] += xt[-1]
        return values

    def cons_jac(xt):
        jac = both(xt)[1]
        r = np.zeros((jac.shape[0], 1))
        r[:n_mods] = 1.0
        return np.hstack([jac, r])

    e_r = np.zeros(len(x) + 1)
    e_r[-1] = 1.0
    start = both(np.r_[x, 0.0])[0]
    res = scipy.optimize.minimize(lambda xt: xt[-1], np.r_[x, float(-start[:n_mods].min())], jac=lambda xt: e_r,
                                  method="SLSQP", constraints=[dict(type="ineq", fun=cons, jac=cons_jac)],
                                  options=dict(maxiter=iterations, ftol=1e-9))
    return res.x[:-1] if penalised(crit, make, res.x[:-1]) <= penalised(crit, make, x) else x


def penalised(crit, make, x):
    """:meth:`LoopsCriterion.__call__` at ``x`` (20 where the Riccati design has no solution)."""
    try:
        return crit(make(x))
    except UserError:
        return 20.0


def mixed(a, b):
    """The law half-way between the designs ``a`` and ``b``: their numbers averaged (``onboard.schedule.at_speed``
    at the mid speed; the filter, if any, the same in both)."""
    fields = dict((f, 0.5 * (np.asarray(getattr(a, f), dtype=float) + np.asarray(getattr(b, f), dtype=float)))
                  for f in LAW_FIELDS)
    if getattr(a, "M", None) is not None:
        fields["M"] = 0.5 * (a.M + b.M)
    if getattr(a, "K_f", None) is not None:
        fields["K_f"] = 0.5 * (a.K_f + b.K_f)
    return replace(a, **fields)


def _long_loop_bounded(crit, d):
    """True when the long-delay bounds (if any) are finite at ``d``: that loop is stable, SLSQP has a slope."""
    return ((crit.transient is None or math.isfinite(crit.transient_energy(d)))
            and (crit.long_duty is None or math.isfinite(crit.long_duty_rms(d))))


def tune_entry(crit, d0, x, iterations):
    """``theta`` of one entry tuned from ``x`` (module docstring): a Nelder-Mead round first if ``x``'s penalised
    criterion is 10 or more (a loop unstable at the brick's latency or 9 ms, or the long-delay loop), a round
    without the long-delay bounds if they are infinite at ``x``, then the epigraph round with every bound. If that
    ends with a bound broken or a loop unstable, the same from ``theta = 0`` (this speed's Riccati design), and the
    better of the two by the penalised criterion.
    ``crit`` is sampled (:meth:`LoopsCriterion.sample`) for ``d0``'s bike."""
    def make(theta):
        return perturbed(d0, theta)
    with warnings.catch_warnings():
        # SLSQP's trial points near the unit circle make the Lyapunov equations ill-conditioned; the figures
        # there are judged by the eigenvalues, not by those solutions
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        x = _tuned_from(crit, make, d0, np.array(x, dtype=float), iterations)
        if not _meets(crit, make(x)) and np.any(x != 0.0):
            alt = _tuned_from(crit, make, d0, np.zeros_like(x), iterations)
            if penalised(crit, make, alt) < penalised(crit, make, x):
                x = alt
    return x


def _meets(crit, d):
    """Every loop stable and every bound kept (the penalised criterion is the largest ``|eig|`` alone)."""
    rhos, _, _ = crit.parts(d)
    return rhos.max() < 1.0 and crit(d) <= rhos.max() + 5.0 * BOUND_SLACK


#: how far past a bound (relative, or absolute for the sign share) SLSQP's end still counts as keeping it
BOUND_SLACK = 1e-4


def _tuned_from(crit, make, d0, x, iterations):
    """:func:`tune_entry`'s rounds from one start."""
    if penalised(crit, make, x) >= 10.0:
        x = scipy.optimize.minimize(lambda th: penalised(crit, make, th), x, method="Nelder-Mead",
                                    options=dict(maxfev=10 * iterations, xatol=1e-6, fatol=1e-8, adaptive=True)).x
    bounds = (crit.transient, crit.long_duty)
    if not _long_loop_bounded(crit, make(x)):
        crit.transient = crit.long_duty = None
        try:
            x = epigraph_round(crit, make, x, iterations, d0)
        finally:
            crit.transient, crit.long_duty = bounds
    x = epigraph_round(crit, make, x, iterations, d0)
    if not _meets(crit, make(x)):
        # SLSQP can stop a little outside a bound (at its iteration limit, or a line search that fails): a fresh
        # round from there (its quasi-Newton matrix reset) usually lands inside
        x = epigraph_round(crit, make, x, iterations, d0)
    return x


@dataclass
class EntryResult:
    """One entry of one sweep: its speed, ``theta``, the loops' largest ``|eig|`` (and half-way to its inner
    neighbour), the noise figures at the brick's latency and 9 ms, the long-delay bounds' values, CPU s."""
    speed_mps: float
    theta: np.ndarray
    rhos: np.ndarray
    chatter: tuple
    transient: float
    duty_rms: float
    cpu_s: float

    def describe(self):
        f2, f9 = self.chatter
        return ("%.3f m/s: largest |eig| %.4f; sign %.3f / %.3f, lean %.4f / %.4f deg; transient %s, duty RMS %s "
                "(%.0f s CPU)"
                % (self.speed_mps, float(np.max(self.rhos)), f2.sign_change_share, f9.sign_change_share,
                   math.degrees(f2.lean_rms_rad), math.degrees(f9.lean_rms_rad), "-" if self.transient is None else "%.3f" % self.transient,
                   "-" if self.duty_rms is None else "%.1f %%" % (100 * self.duty_rms), self.cpu_s))


def sweep_order(speeds, below_mps, design_speed):
    """``[(speed, inner neighbour or None)]``: the tuned speeds (``>= below_mps``) from the one nearest the
    riding speed outward, up then down, each after the neighbour it is chained to."""
    tuned = [v for v in speeds if v >= below_mps]
    if not tuned:
        raise UserError("design.tuned_design.below_mps %g m/s: no scheduled speed is at or above it" % below_mps)
    first = min(tuned, key=lambda v: abs(v - design_speed))
    order = [(first, None)]
    for side in ([v for v in tuned if v > first], [v for v in tuned if v < first][::-1]):
        inner = first
        for v in side:
            order.append((v, inner))
            inner = v
    return order


def moved(old, new):
    """The largest relative change of any law number between two ``theta`` (``(1 + new) / (1 + old) - 1``)."""
    return float(np.max(np.abs((1.0 + np.asarray(new)) / (1.0 + np.asarray(old)) - 1.0)))


def tune_one(params, tuning, d0, start, neighbour=None):
    """``(design, EntryResult)``: one entry's search (:func:`tune_entry`) from ``start`` with ``tuning``'s loops and
    bounds, and the loops half-way to the ``neighbour`` design (an entry already tuned) bounded too."""
    t0 = _cpu()
    v = d0.speed_mps
    crit = LoopsCriterion(params, v, tuning.loops, tuning.sign_share_max, tuning.lean_cap, lean_goal=tuning.lean_goal)
    crit.transient, crit.long_duty = tuning.transient, tuning.duty_rms
    crit.sample(d0)
    if neighbour is not None:
        crit.beside(neighbour)
    x = tune_entry(crit, d0, start, tuning.iterations)
    d = perturbed(d0, x)
    rhos, f2, f9 = crit.parts(d)
    return d, EntryResult(v, x, rhos, (f2, f9), None if crit.transient is None else crit.transient_energy(d),
                          None if crit.long_duty is None else crit.long_duty_rms(d), _cpu() - t0)


def tune_schedule(params, settings, tuning, starts=None, log=None):
    """``(designs by speed, [sweep results])``: every scheduled speed's design, the tuned ones' laws searched
    (module docstring) in :func:`sweep_order`: the first from ``theta = 0`` (from nothing but the parameters),
    each next from its inner neighbour's law numbers as tuned (:func:`thetas_of` of them on this speed's design:
    the brick interpolates the numbers, and a number that changes sign between speeds, as ``K[1]`` does near
    0.45 m/s, is far from its neighbour in relative terms; and what a file gives back, so that a file's entries
    can be re-searched one by one, its drift check); ``starts``
    (``{speed: theta}``) overrides a start. Then ``tuning.polish`` sweeps more, each entry from its own last
    numbers, stopping early when one moves no number by more than :data:`POLISH_RTOL`. ``log(line)`` hears each
    entry as it is done."""
    from ev3bike.physics import state_space
    speeds = default_speeds(params)
    order = sweep_order(speeds, tuning.below_mps, float(params.design.design_speed))
    d0s = {v: design_at(state_space(params, v), settings, v) for v in speeds}
    sweeps, previous = [], None
    for sweep in range(1 + tuning.polish):
        designs, results = dict(d0s), []
        for v, inner in order:
            if previous is not None:
                x0 = thetas_of(d0s[v], previous[v])
            elif starts and v in starts:
                x0 = np.asarray(starts[v], dtype=float)
            elif inner is not None:
                x0 = thetas_of(d0s[v], designs[inner])
            else:
                x0 = np.zeros(n_theta(d0s[v]))
            designs[v], result = tune_one(params, tuning, d0s[v], x0, None if inner is None else designs[inner])
            results.append(result)
            if log is not None:
                log("sweep %d, %s" % (sweep, result.describe()))
        change = None if previous is None else max(
            moved(thetas_of(d0s[r.speed_mps], previous[r.speed_mps]), r.theta) for r in results)
        sweeps.append((results, change))
        previous = designs
        if log is not None and change is not None:
            log("sweep %d moved the law's numbers by at most %.3g (relative)" % (sweep, change))
        if change is not None and change <= POLISH_RTOL:
            break
    return [designs[v] for v in speeds], sweeps


def _cpu():
    import time
    return time.process_time()


def whole_loop_checks(designs, plant_at):
    """:class:`StabilityCheck` of a tuned schedule: at every entry the brick's own check (its controller loop over
    ``[x; u_prev]`` and its predictor ``Ad - L C``, on the file's model: ``onboard.stability``, which refuses an
    entry that fails it) and the whole loop (``schedule.observer_loop``: the true plant ``plant_at(v)``, the law and
    its predictor) at every entry and half-way: :func:`latency_checks` of the schedule as one sheet, whose law there
    is the brick's ``lqr_current`` interpolation (``K``, ``M`` and the rest apart in speed, ``K M`` formed from
    them), the latency none of its own (``latency_s`` None: the bike's of ``plant_at``).

    A tuned law's model is the bike at its design latency, not at the brick's: its controller and predictor
    loops (by the separation principle the whole loop on that model) say nothing of the brick's own latency, so
    the whole loop on the bike at that latency is checked too; and a file the tool writes unforced is one the
    brick loads."""
    checks = [StabilityCheck(d.speed_mps, "scheduled", d.closed_loop_max_abs_eig, d.estimator_max_abs_eig)
              for d in designs]
    whole = latency_checks([SheetEntry(d, 0.0) for d in designs], lambda v, _t: plant_at(v), [0.0], designs[0].C)
    checks += [replace(c, latency_s=None) for c in whole]
    checks.sort(key=lambda c: c.speed_mps)
    return checks


def tuned_schedule(params, tuning=None, starts=None, log=None):
    """The :class:`~ev3bike.design.schedule.Schedule` ``ev3bike design --tune`` writes. With one sheet (no
    ``design.tuned_design.sheets``), ``lqr_current``: the parameters' ``design.tuned_design`` start weights' Riccati
    design at every speed, the entries from ``tuning.below_mps`` up tuned (:func:`tune_schedule`), checked by
    :func:`whole_loop_checks` on the bike at the brick's latency (``design.latency_s``). With several,
    ``lqr_current_by_latency``: :func:`sheets_schedule`. Also returns the sweeps (``schedule.sweeps``, None when no
    sheet is tuned)."""
    tuning = TuneSettings.from_params(params) if tuning is None else tuning
    sheets = tuning.sheets
    if len(sheets) > 1:
        return sheets_schedule(params, tuning, sheets, starts=starts, log=log)
    settings = DesignSettings.from_params(params, tuned=True)
    designs, sweeps = tune_schedule(params, settings, tuning, starts=starts, log=log)
    brick_s = float(params.design.latency_s)

    def plant_at(v):
        return bike_plant(params, v, settings.sample_time_s, brick_s)
    schedule = Schedule(params, settings, designs, whole_loop_checks(designs, plant_at))
    schedule.sweeps = sweeps
    return schedule


def sheet_settings(params, design):
    """The :class:`DesignSettings` of one sheet: ``design`` ``"tuned"`` (``design.tuned_design``'s start, at its own
    ``latency_s``) or a Riccati sheet's design latency (s: the default design, ``design.current_design``'s weights,
    made for that latency)."""
    if design == "tuned":
        return DesignSettings.from_params(params, tuned=True)
    return DesignSettings.from_params(params, current=True, latency_s=float(design))


def describe_sheet(params, latency_s, design):
    """One line for the file's comments and the summary: what the sheet at ``latency_s`` is."""
    s = sheet_settings(params, design)
    if design == "tuned":
        return ("at a measured %g ms: the tuned law (design.tuned_design's search; its model the bike at %g ms)"
                % (1000.0 * latency_s, 1000.0 * s.latency_s))
    return ("at a measured %g ms: the Riccati lqr_current of design.current_design's weights designed at %g ms "
            "(its model the bike at %g ms)" % (1000.0 * latency_s, 1000.0 * s.latency_s, 1000.0 * s.latency_s))


#: the measured latencies the whole loop of a latency-scheduled law is checked at: every this many s from 0 to one
#: step past the issue's 9 ms or the last sheet, whichever is later (below the tick), and each sheet's own
LATENCY_STEP_S = 0.0005


def latency_grid(sheet_latencies, sample_time_s, step_s=LATENCY_STEP_S):
    """The measured latencies (s) :func:`latency_checks` looks at: ``0, step, ...`` up to one step past the last
    sheet or :data:`CHATTER_S` (the law is clamped beyond its last sheet: the check sees the clamp too), below
    ``sample_time_s``, and the sheets' own."""
    top = max(max(sheet_latencies), CHATTER_S) + step_s
    n = int(round(top / step_s))
    grid = set(round(i * step_s, 9) for i in range(n + 1) if i * step_s < sample_time_s - 1e-12)
    return sorted(grid | set(float(t) for t in sheet_latencies))


def latency_checks(entries, plant_at, latencies, C):
    """:class:`StabilityCheck` of a latency-scheduled law (``entries``: :class:`SheetEntry`, sorted by (latency,
    speed)): at every measured latency of ``latencies`` the whole loop (``schedule.observer_loop``) of the bike there,
    ``plant_at(v, t)``, closed by the law the brick blends for that latency and speed (its formed constants: the
    brick's own blend, ``onboard.laws.lqr_current_by_latency.law_at``), at every scheduled speed and half-way between
    neighbouring ones. A failure's line names the latency and the speed."""
    from ev3bike.onboard.laws.lqr_current_by_latency import law_at
    speeds = sorted(set(e.speed_mps for e in entries))
    places = [(v, "whole", "") for v in speeds] + [
        (0.5 * (a + b), "between", "between %g and %g" % (a, b)) for a, b in zip(speeds, speeds[1:])]
    checks = []
    for t in latencies:
        for v, kind, note in places:
            law = [np.asarray(x, dtype=float) for x in law_at(entries, t, v, LAW_FIELDS + ("KM",))]
            m = float(np.max(np.abs(np.linalg.eigvals(observer_loop(plant_at(v, t), law[:6], C, KM=law[6])))))
            checks.append(StabilityCheck(v, kind, m, m, note, latency_s=t))
    checks.sort(key=lambda c: (c.latency_s, c.speed_mps))
    return checks


class SheetEntry:
    """A design as an entry of its sheet: the law's numbers of ``design`` (``K`` as the file's row of 4) and the
    sheet's measured ``latency_s`` (not the design's own latency: a tuned sheet's model is the bike at another).
    ``law_at`` forms its ``K M`` as the brick does."""

    def __init__(self, design, latency_s):
        self.latency_s = float(latency_s)
        self.speed_mps = design.speed_mps
        for f in LAW_FIELDS + ("M",):
            setattr(self, f, getattr(design, f))
        self.K = np.asarray(design.K, dtype=float).ravel()


def sheets_schedule(params, tuning, sheets, starts=None, log=None):
    """The latency-scheduled :class:`~ev3bike.design.schedule.Schedule` (``lqr_current_by_latency``): a sheet of
    entries at every scheduled speed for each measured latency of ``sheets``, the tuned one searched
    (:func:`tune_schedule`), the others Riccati designs (:func:`sheet_settings`), assembled and checked by
    :func:`sheets_assembled`."""
    from ev3bike.physics import state_space
    speeds = default_speeds(params)
    designs, latencies, sweeps = [], [], None
    for latency, design in sheets:
        settings = sheet_settings(params, design)
        if design == "tuned":
            sheet, sweeps = tune_schedule(params, settings, tuning, starts=starts, log=log)
        else:
            sheet = [design_at(state_space(params, v), settings, v) for v in speeds]
        designs += sheet
        latencies += [float(latency)] * len(sheet)
    schedule = sheets_assembled(params, sheets, designs, latencies)
    schedule.sweeps = sweeps
    return schedule


def sheets_assembled(params, sheets, designs, latencies):
    """The latency-scheduled :class:`~ev3bike.design.schedule.Schedule` of ``designs`` (``designs[i]`` an entry of
    the sheet at the measured latency ``latencies[i]``, s) for the ``sheets`` ``[(latency, design name)]`` of
    :func:`sheets_schedule`, which searched or made them; a file's own entries for its drift check. Checked: the
    brick's own check of every entry (its controller loop over ``[x; u_prev]`` and ``Ad - L C`` on its model) and
    :func:`latency_checks` on :func:`latency_grid`. The file's provenance is the tuned sheet's settings (the first
    sheet's when none is tuned); each sheet's own in its comments (:func:`describe_sheet`)."""
    named = [design for _, design in sheets]
    provenance = sheet_settings(params, "tuned" if "tuned" in named else named[0])
    settings = replace(provenance, by_latency=True)
    Ts = settings.sample_time_s

    def plant_at(v, t):
        return bike_plant(params, v, Ts, t)
    checks = [StabilityCheck(d.speed_mps, "scheduled", d.closed_loop_max_abs_eig, d.estimator_max_abs_eig,
                             "the sheet at %g ms" % (1000.0 * t)) for d, t in zip(designs, latencies)]
    entries = [SheetEntry(d, t) for d, t in zip(designs, latencies)]
    checks += latency_checks(entries, plant_at, latency_grid([t for t, _ in sheets], Ts), designs[0].C)
    described = [(float(latency), describe_sheet(params, latency, design)) for latency, design in sheets]
    return Schedule(params, settings, designs, checks, latencies=latencies, sheets=described)


#: a current-estimate law's numbers in a gains file's entry (the rest of it is the model)
_LAW = ("K", "K_u", "L", "M")


def retuned(params, gains, log=None):
    """The drift check of a tuned gains file (``gains``: ``ev3bike.onboard.gains.load_gains``'s): ``[(measured
    latency s, speed, largest relative difference)]`` of every entry of every sheet (an ``lqr_current`` file is one
    sheet, at the brick's latency). A tuned sheet's entry against one search of :func:`tune_schedule`'s sweep redone
    at that speed from the file itself (its inner neighbour's entry as written, the first from nothing), with the
    parameters' ``design.tuned_design``, the whole sheet one sweep's search; an entry below ``below_mps`` against
    the Riccati start made again; a Riccati sheet's entry against its design made again (:func:`sheet_settings`, no
    search). Every entry's law ``K, K_u, L, M`` (a tuned sheet's element by element) and its model ``Ad, Bd,
    Bd_prev`` (the predictor's, which no search changes: each sheet's design at that speed; of its largest element,
    a model has zeros). A file the tool wrote and nobody changed gives differences at rounding level. Raises :class:`UserError` for a tuning with
    polish sweeps (their starts are not in the file) or a file whose law, latencies or speeds are not the
    parameters'."""
    from ev3bike.physics import state_space
    tuning = TuneSettings.from_params(params)
    sheets = tuning.sheets
    if tuning.polish and any(d == "tuned" for _, d in sheets):
        raise UserError("design.tuned_design.polish %d: a polished file's starts are not in it; the check redoes "
                        "the one sweep of polish: 0" % tuning.polish)
    speeds = default_speeds(params)
    kind = "lqr_current" if len(sheets) == 1 else "lqr_current_by_latency"
    by_sheet = {}
    for e in gains.schedule:
        by_sheet.setdefault(float(getattr(e, "latency_s", sheets[0][0])), {})[e.speed_mps] = e
    got = sorted((t, sorted(by_sheet[t])) for t in by_sheet)
    want = [(float(t), speeds) for t, _ in sheets]
    if gains.controller.get("kind") != kind or got != want:
        raise UserError("the gains file's law (%s, sheets at [latency s, speeds m/s] %s) is not what "
                        "design.tuned_design writes (%s, %s)" % (gains.controller.get("kind"), got, kind, want))
    out = []
    for latency, design in sheets:
        entries = by_sheet[float(latency)]
        settings = sheet_settings(params, design)
        d0s = {v: design_at(state_space(params, v), settings, v) for v in speeds}
        def diff(d, e):         # element by element for the searched numbers; a model's zeros: of its largest
            out = 0.0
            for n in _LAW + ("Ad", "Bd", "Bd_prev"):
                a, b = (np.asarray(getattr(x, n), dtype=float).ravel() for x in (d, e))
                out = max(out, float(np.max(np.abs(a / b - 1.0))) if design == "tuned" and n in _LAW
                          else float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
            return out
        if design != "tuned":
            for v in speeds:
                out.append((float(latency), v, diff(d0s[v], entries[v])))
            if log is not None:
                log("the sheet at %g ms: the Riccati design made again gives its numbers to %.3g"
                    % (1000.0 * latency, max(r[2] for r in out if r[0] == float(latency))))
            continue

        def written(v):             # the entry's law as written, on this speed's model
            return as_written(d0s[v], entries[v])
        for v, inner in sweep_order(speeds, tuning.below_mps, float(params.design.design_speed)):
            start = np.zeros(n_theta(d0s[v])) if inner is None else thetas_of(d0s[v], written(inner))
            d, result = tune_one(params, tuning, d0s[v], start, None if inner is None else written(inner))
            out.append((float(latency), v, diff(d, entries[v])))
            if log is not None:
                log("the sheet at %g ms, %.3f m/s: the search from the file gives its numbers to %.3g (%.0f s CPU)"
                    % (1000.0 * latency, v, out[-1][2], result.cpu_s))
        # the entries below below_mps keep the Riccati start (tune_schedule): that design made again
        out += [(float(latency), v, diff(d0s[v], entries[v])) for v in speeds if v < tuning.below_mps]
    return out
