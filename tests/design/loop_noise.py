"""A long simulated run of a design's linear loop under the simulated bike's noise, step by step.

The reference that ``envelope.noise_figures`` (a Lyapunov equation) is checked against: the loop of
``envelope.loop`` written out one tick at a time, with the process noise ``w ~ N(0, W)`` on the plant
and the sensor noise ``v ~ N(0, V)`` entering where the brick's law reads it, this tick's readings in
this tick's duty (``-K M v``) and in the estimate's correction (``L v``). With a duty filter
(``lqr_shaped``) the noise passes the filter's direct term ``df`` and feeds its state.
"""
import numpy as np

from ev3bike.design import envelope


def simulated_duty(d, W, V, seed, latency_s=0.002, n=60000, settle=2000):
    """The duty of ``n`` ticks of the loop of ``d`` at gain 1 and ``latency_s``, the first ``settle`` dropped."""
    T, h = envelope.loop(d, 1.0, latency_s)
    _, Bd, _ = envelope.true_plant(d, 1.0, latency_s)
    shaped = d.duty_filter is not None
    df = d.duty_filter[2] if shaped else 1.0
    v_v = -(d.K @ d.M)[0]                   # this tick's sensor noise in this tick's command
    rng = np.random.RandomState(seed)
    w = rng.normal(size=(n, 2)) * np.sqrt(np.diag(W))
    v = rng.normal(size=(n, 2)) * np.sqrt(np.diag(V))
    z, u = np.zeros(T.shape[0]), np.empty(n)
    for k in range(n):
        e = df * (v_v @ v[k])
        u[k] = T[4] @ z + e
        z = T @ z
        z[:4] += d.Gd @ w[k] + Bd.ravel() * e
        z[4] += e
        z[4 + h:8 + h] += d.L @ v[k] + d.Bd.ravel() * e
        if shaped:
            z[-1] += v_v @ v[k]
    return u[settle:]
