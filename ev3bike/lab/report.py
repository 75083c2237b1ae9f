"""One self-contained HTML page putting models side by side on a log.

``report(log, models, out)`` writes the page: a headline sentence per pair of
consecutive models ("adding deadzone cut the held-out 10-step error by 85 %"),
the fit table with the held-out error, measured and every model's k-step
prediction on the same axes (as MATLAB's ``compare(data, m1, m2, k)``), the
k-step residuals of every model on one shared scale, the residual tests
(whiteness, input cross-correlation) with their verdicts and figures, and the
diagnosis of the first and the last model. Figures are PNGs inlined as
``data:`` URIs and the style is in the page: it needs no network and no other
file ("watch the error fall" is this page: the nominal model first, then the
model with the effect ``lab add`` found).

Held-out error: the ticks of the odd 5-s blocks (:func:`ev3bike.lab.diagnose.split_masks`),
the ones ``lab add`` and ``diagnose`` never fit on; the error of a model is its
mean squared k-step error per channel relative to the first model's on the same
ticks, averaged over the two channels (steer encoder, gyro).
"""
import base64
import html
import io
import os

import numpy as np

from ev3bike.lab.compare import FREE_RUN_NOTE, compare
from ev3bike.lab.diagnose import SCORE_HORIZONS, diagnose, finite, split_masks, telling_conditions
from ev3bike.lab.figures import COLOURS, overlay_figure, resid_tests_figure, residual_figure
from ev3bike.lab.predict import CHANNELS

HEADLINE_K = 10
OVERLAY_S = 6.0


def model_labels(models, sources=None):
    """Names that tell the models apart: the model's name, with its file where two share one.

    ``sources``: what the user named each model by (a file or a parameters name), or None.
    Never two alike: a name still shared after that gets its position, ``#2``.
    """
    sources = list(sources) if sources is not None else [None] * len(models)
    names = [m.name for m in models]
    labels = []
    for m, src in zip(models, sources):
        label = m.name
        if names.count(m.name) > 1 and src:
            shown = os.path.basename(src) if os.path.exists(src) else src
            label = "%s (%s)" % (m.name, shown) if shown != m.name else m.name
        labels.append(label)
    out = []
    for i, label in enumerate(labels):
        out.append(label if labels.count(label) == 1 else "%s #%d" % (label, i + 1))
    return out


def change_words(a, b):
    """What turns model ``a`` into model ``b``, in words: "adding deadzone", "changing lag tau 0.03 -> 0.02"."""
    ea = {e.name: e for e in a.effects}
    eb = {e.name: e for e in b.effects}
    parts = []
    added = [n for n in eb if n not in ea]
    removed = [n for n in ea if n not in eb]
    if added:
        parts.append("adding " + " and ".join(added))
    if removed:
        parts.append("removing " + " and ".join(removed))
    for n in eb:
        if n in ea and ea[n].values != eb[n].values:
            ch = ["%s %.4g -> %.4g" % (k, ea[n].values[k], v) for k, v in eb[n].values.items()
                  if ea[n].values.get(k) != v]
            parts.append("changing %s %s" % (n, ", ".join(ch)))
    if a.params_ref != b.params_ref:
        parts.append("the bike %s instead of %s" % (b.params_ref, a.params_ref))
    if abs(a.speed_mps - b.speed_mps) > 1e-9:
        parts.append("freezing the speed at %.3g instead of %.3g m/s" % (b.speed_mps, a.speed_mps))
    return ", ".join(parts)


class Report(object):
    """What :func:`report` wrote: ``path``, ``comparisons``, ``diagnoses``, ``labels``,
    ``heldout[i]`` (model i's held-out error relative to the first model's: ``k10`` at 10 steps,
    ``score`` over 5, 10 and 25 steps as ``diagnose`` scores),
    ``headlines`` (one sentence per pair of consecutive models) and ``html``."""

    def __init__(self, path, comparisons, diagnoses, labels, heldout, headlines, html_text):
        self.path = path
        self.comparisons = comparisons
        self.diagnoses = diagnoses
        self.labels = labels
        self.heldout = heldout
        self.headlines = headlines
        self.html = html_text

    def __repr__(self):
        return "Report(%r: %s)" % (self.path, "; ".join(self.headlines) or "one model")

    def _repr_html_(self):
        return self.html


def heldout_mse(comps, log, horizons=SCORE_HORIZONS + (HEADLINE_K,)):
    """``[model][k]``: held-out mean squared k-step error per channel (steer, gyro), SI units.

    All models are scored on the same ticks: the odd 5-s blocks where every model has a
    k-step prediction.
    """
    _, test, _ = split_masks(log)
    out = [dict() for _ in comps]
    for k in sorted(set(horizons)):
        if not all(k in c.horizons for c in comps):
            continue
        ok = test.copy()
        for c in comps:
            ok &= c.mask & ~np.isnan(c.prediction.yhat[k][:, 0])
        if np.count_nonzero(ok) < 10:
            continue
        for i, c in enumerate(comps):
            out[i][k] = np.mean(c.prediction.error(k)[ok] ** 2, axis=0)
    return out


def relative_error(mse, i, ref, ks):
    """Model ``i``'s held-out error relative to model ``ref``'s: mean over horizons ``ks`` and both
    channels of the MSE ratio (1 = the same; None where a horizon has no score)."""
    if not all(k in mse[i] and k in mse[ref] for k in ks):
        return None
    return float(np.mean([mse[i][k] / mse[ref][k] for k in ks]))


def headline(label_a, label_b, words, ratio, k=HEADLINE_K):
    """One sentence: ``words`` (what changed) and how the held-out k-step error moved."""
    what = words or ("%s instead of %s" % (label_b, label_a))
    if ratio is None:
        return "%s: no held-out %d-step error to compare (ride too short)" % (what, k)
    change = 100.0 * (1.0 - ratio)
    if abs(change) < 0.5:
        return "%s left the held-out %d-step error unchanged (%s vs %s)" % (what, k, label_b, label_a)
    verb = "cut" if change > 0 else "raised"
    return "%s %s the held-out %d-step error by %.0f %% (%s vs %s)" % (what, verb, k, abs(change), label_b, label_a)


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _e(text):
    return html.escape(str(text))


def _pct(ratio):
    return "" if ratio is None else "%+.0f %%" % (-100.0 * (1.0 - ratio))


def _diagnosis_html(d, label):
    rows = []
    for f in d.ranking:
        rows.append("<tr%s><td>%s</td><td>%s = %.4g &plusmn; %s %s</td><td>%+.1f %%</td><td>%+.1f %%</td>"
                    "<td>%s</td></tr>" % (' class="sig"' if f.significant else "", _e(f.name), _e(f.param),
                                          f.value, finite(f.stderr, "%.2g"), _e(f.unit), -100 * (1 - f.fit_error),
                                          -100 * f.reduction, finite(f.z, "%.1f")))
    conds = []
    shown, universal = telling_conditions(d.conditions)
    for c in shown:
        r = "n/a (too few ticks)" if c["ratio"] is None else "%.2fx the error elsewhere" % c["ratio"]
        conds.append("<tr><td>%s</td><td>%.0f %%</td><td>%s</td></tr>" % (_e(c["condition"]), 100 * c["share"], r))
    wins = ", ".join("%.1f-%.1f s (%.1fx the median)" % (w["t0_s"], w["t1_s"], w["ratio_to_median"])
                     for w in d.windows)
    return ("<h3>%s</h3><p class=\"verdict\">%s</p>"
            "<p>Worst 1-s windows of the 10-step error: %s</p>"
            "<table><tr><th>operating condition</th><th>ticks</th><th>10-step error inside</th></tr>%s</table>%s"
            "<p>Candidates: parameter fitted on the 1-2-step errors of the even 5-s blocks; k-step error "
            "(5, 10, 25 ticks) scored on the odd blocks; z = standard errors from none.</p>"
            "<table><tr><th>effect</th><th>fitted parameter</th><th>fit 1-2</th><th>held-out</th><th>z</th></tr>"
            "%s</table>" % (_e(label), _e(d.verdict), _e(wins or "none"), "".join(conds),
                            "<p class=\"note\">Not a condition, true on nearly every tick: %s.</p>"
                            % _e(", ".join("%s (%.0f %%)" % (c["condition"], 100 * c["share"]) for c in universal))
                            if universal else "", "".join(rows)))


STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1040px; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #ccc; }
.headline { font-size: 1.25em; font-weight: 600; margin: 0.3em 0; }
.note { color: #555; font-size: 0.9em; }
table { border-collapse: collapse; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
td { white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
tr.sig td { background: #fff3d6; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; margin-right: 0.4em; vertical-align: -0.1em; }
.verdict { font-weight: 600; }
img { max-width: 100%; }
"""


def render(log, comps, labels, heldout, headlines, diags, diag_labels, k=HEADLINE_K):
    """The page's HTML text."""
    horizons = comps[0].horizons
    worst = comps[0].worst_windows(k)
    t = log.t_s[comps[0].mask]
    if worst:
        mid = 0.5 * (worst[0][0] + worst[0][1])
    else:
        mid = float(t[len(t) // 2]) if len(t) else 0.0
    lo = max(float(t[0]) if len(t) else 0.0, mid - OVERLAY_S / 2)
    window = (lo, lo + OVERLAY_S)
    L = ["<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">",
         "<title>Model lab report: %s</title><style>%s</style></head><body>" % (_e(os.path.basename(log.source)), STYLE),
         "<h1>Model lab report: %s</h1>" % _e(os.path.basename(log.source))]
    for h in headlines:
        L.append("<p class=\"headline\">%s</p>" % _e(h))
    L.append("<p class=\"note\">Log <code>%s</code>: %d ticks, %d free-riding segment(s). %s</p>"
             % (_e(log.source), len(log), len(log.segments()), _e(FREE_RUN_NOTE)))
    for w in log.warnings:
        L.append("<p class=\"note\">log: %s</p>" % _e(w))
    L.append("<h2>Fit of the k-step-ahead prediction</h2><table><tr><th>model</th>")
    L += ["<th>%s %d-step</th>" % (ch, kk) for kk in horizons for ch in CHANNELS]
    L += ["<th>held-out %d-step error</th><th>held-out 5/10/25-step error</th></tr>" % k]
    for i, c in enumerate(comps):
        cells = "".join("<td>%.1f %%</td>" % c.fit[kk][j] for kk in horizons for j in (0, 1))
        h = heldout[i]
        L.append("<tr><td><span class=\"swatch\" style=\"background:%s\"></span>%s</td>%s<td>%s</td><td>%s</td></tr>"
                 % (COLOURS[i % len(COLOURS)], _e(labels[i]), cells, "reference" if i == 0 else _pct(h["k10"]),
                    "reference" if i == 0 else _pct(h["score"])))
    L.append("</table><p class=\"note\">Fit %% as MATLAB's <code>compare</code>: 100 (1 - |y - yhat| / |y - mean(y)|), "
             "over every free-riding tick. 1-step = the innovations; %d-step = %.0f ms ahead. Held-out error: "
             "the mean squared k-step error on the odd 5-s blocks (never fitted on by <code>lab add</code>) "
             "relative to the first model's, averaged over steer and gyro.</p>" % (k, 1000 * k * log.dt_s))
    L.append("<h2>Measured and predicted</h2><p class=\"note\">%.1f-%.1f s, around the first model's worst 1-s "
             "window.</p><img alt=\"measured and predicted\" src=\"%s\">"
             % (window[0], window[1], _png(overlay_figure(comps, labels, k, window))))
    L.append("<h2>Residuals on one scale</h2><img alt=\"residuals\" src=\"%s\">" % _png(residual_figure(comps, labels, k, shade=split_masks(log)[1])))
    L.append("<h2>Residual tests</h2><table><tr><th>model</th><th>steer whiteness</th><th>gyro whiteness</th>"
             "<th>steer vs u</th><th>gyro vs u</th></tr>")
    for i, c in enumerate(comps):
        cells = ["%s (Ljung-Box p = %.2g)" % ("white" if c.whiteness[ch]["white"] else "not white",
                                            c.whiteness[ch]["p"]) for ch in CHANNELS]
        cells += ["%s (largest |r| %.2f at lag %d, band %.3f)"
                  % ("independent" if c.xcorr[ch]["independent"] else "correlated", c.xcorr[ch]["peak"],
                     c.xcorr[ch]["peak_lag"], c.band) for ch in CHANNELS]
        L.append("<tr><td>%s</td>%s</tr>" % (_e(labels[i]), "".join("<td>%s</td>" % _e(x) for x in cells)))
    L.append("</table>")
    for i, c in enumerate(comps):
        L.append("<img alt=\"residual tests of %s\" src=\"%s\">" % (_e(labels[i]), _png(resid_tests_figure(c, labels[i]))))
    if diags:
        L.append("<h2>Diagnosis</h2>")
        for d, label in zip(diags, diag_labels):
            L.append(_diagnosis_html(d, label))
    L.append("</body></html>")
    return "\n".join(L)


def report(log, models, out, diagnose_models="first-last", sources=None, effects=None, progress=None):
    """Write the page (module docstring) to ``out`` (a ``.html`` file); returns a :class:`Report`.

    ``diagnose_models``: "first-last", "all" or None; ``effects``: the candidates the diagnosis
    tries (default: the whole library); ``sources``: how the user named each model (for labels);
    ``progress(text)``: called before each slow step (each comparison, each candidate of a diagnosis).
    """
    models = list(models)
    labels = model_labels(models, sources)
    comps = []
    for m, label in zip(models, labels):
        if progress:
            progress("compare")
        comps.append(compare(log, m))
    mse = heldout_mse(comps, log)
    heldout = [dict(k10=relative_error(mse, i, 0, (HEADLINE_K,)), score=relative_error(mse, i, 0, SCORE_HORIZONS))
               for i in range(len(comps))]
    headlines = [headline(labels[i - 1], labels[i], change_words(models[i - 1], models[i]),
                          relative_error(mse, i, i - 1, (HEADLINE_K,)))
                 for i in range(1, len(models))]
    picks = []
    if diagnose_models == "first-last":
        picks = [0] + ([len(models) - 1] if len(models) > 1 else [])
    elif diagnose_models == "all":
        picks = list(range(len(models)))
    diags = []
    for i in picks:
        diags.append(diagnose(log, models[i], effects=effects, progress=progress))
    text = render(log, comps, labels, heldout, headlines, diags, [labels[i] for i in picks])
    from ev3bike.outputs import write_text
    write_text(out, text, "--out")      # atomic: a crash never leaves half a page (docs/outputs.md)
    return Report(out, comps, diags, labels, heldout, headlines, text)
