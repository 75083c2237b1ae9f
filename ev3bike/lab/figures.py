"""The lab's figures, as matplotlib figures (they show inline in a notebook; ``savefig`` writes them).

One implementation for ``lab compare --plots`` (:meth:`ev3bike.lab.compare.Comparison.plot`)
and the report page (:mod:`ev3bike.lab.report`): measured and every model's k-step
prediction on the same axes (MATLAB ``compare`` style), the k-step residuals of every
model on one shared scale, and the residual tests (the innovations' autocorrelation and
their cross-correlation with the input u, with the 99 % band, Ljung 1999 section 16.6).
Figures are :class:`matplotlib.figure.Figure` objects made without pyplot: no global state,
no backend to choose.
"""
import numpy as np

from ev3bike.lab.predict import CHANNELS

#: one colour per model (measured is black); the report's browser test looks for them
COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
UNITS = (("steer", "deg"), ("gyro", "deg/s"))


def _figure(**kw):
    from matplotlib.figure import Figure
    return Figure(**kw)


def overlay_figure(comps, labels, k=10, window=None):
    """Measured and every model's k-step prediction on the same axes (one per channel), over ``window`` (s)."""
    log = comps[0].log
    t = log.t_s
    m = comps[0].mask
    if window is not None:
        m = m & (t >= window[0]) & (t <= window[1])
    fig = _figure(figsize=(11, 5.5))
    axes = fig.subplots(2, 1, sharex=True)
    for j, (ch, unit) in enumerate(UNITS):
        ax = axes[j]
        ax.plot(t[m], np.degrees(comps[0].prediction.y[m, j]), "-", color="k", lw=1.6, label="measured")
        for i, c in enumerate(comps):
            ax.plot(t[m], np.degrees(c.prediction.yhat[k][m, j]), "-", color=COLOURS[i % len(COLOURS)], lw=1.2,
                    label="%s: %d-step prediction (fit %.1f %%)" % (labels[i], k, c.fit[k][j]))
        ax.set_ylabel("%s (%s)" % (ch, unit))
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title("measured and %d-step-ahead predictions (%.0f ms ahead; not a free run)"
                      % (k, 1000 * k * log.dt_s))
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _runs(mask):
    idx = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(idx[::2], idx[1::2]))


def residual_figure(comps, labels, k=10, shade=None, shade_label="held-out blocks shaded"):
    """Each model's k-step residuals, one row per model, the same scale in every row of a channel.

    ``shade``: a tick mask drawn grey behind (the report: the held-out blocks); None: each
    model's three worst 1-s windows, orange.
    """
    log = comps[0].log
    t = log.t_s
    n = len(comps)
    fig = _figure(figsize=(11, 1.9 * n + 1.2))
    axes = np.asarray(fig.subplots(n, 2, sharex=True, sharey="col", squeeze=False))
    for i, c in enumerate(comps):
        m = c.mask
        for j, (ch, unit) in enumerate(UNITS):
            ax = axes[i, j]
            if shade is not None:
                for a, b in _runs(shade):
                    ax.axvspan(t[a], t[b - 1], color="#e8e8e8", lw=0)
            else:
                for a, b, _ in c.worst_windows(k):
                    ax.axvspan(a, b, color="orange", alpha=0.3, lw=0)
            ax.plot(t[m], np.degrees(c.prediction.error(k)[m, j]), "-", color=COLOURS[i % len(COLOURS)], lw=0.6)
            ax.set_ylabel("%s (%s)" % (ch, unit), fontsize=8)
            ax.set_title("%s: %s %d-step residual" % (labels[i], ch, k), fontsize=9)
            ax.grid(alpha=0.3)
    for j in range(2):
        axes[-1, j].set_xlabel("time (s); %s" % (shade_label if shade is not None else "worst 1-s windows shaded"))
    fig.tight_layout()
    return fig


def resid_tests_figure(c, label):
    """The residual tests of one model: the innovations' autocorrelation and their cross-correlation
    with the input u, each with its 99 % band."""
    fig = _figure(figsize=(11, 5))
    axes = fig.subplots(2, 2)
    dt_ms = 1000 * c.log.dt_s
    for j, ch in enumerate(CHANNELS):
        a = c.whiteness[ch]["acf"]
        ax = axes[0, j]
        ax.bar(np.arange(len(a)), a, color="k", width=0.6)
        ax.axhspan(-c.band, c.band, color="c", alpha=0.3, label="99 % band")
        ax.set_title("%s: %s innovations, autocorrelation" % (label, ch), fontsize=9)
        ax.set_xlabel("lag (ticks of %.0f ms)" % dt_ms, fontsize=8)
        ax.set_ylabel("autocorrelation", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
        x = c.xcorr[ch]
        ax = axes[1, j]
        ax.bar(x["lags"], x["r"], color="k", width=0.6)
        ax.axhspan(-c.band, c.band, color="c", alpha=0.3, label="99 % band")
        ax.axvline(0, color="0.5", lw=0.5)
        ax.set_title("%s: %s innovation vs input u (lag > 0: u leads)" % (label, ch), fontsize=9)
        ax.set_xlabel("lag (ticks of %.0f ms)" % dt_ms, fontsize=8)
        ax.set_ylabel("cross-correlation", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig
