"""One report putting models side by side on a log: Markdown plus PNGs.

``report(log, models, out_dir)`` writes ``out_dir/report.md`` with the fit table
(k-step fit % per model, channel and horizon), the overlays and residual plots
of each model, the residual tests with their verdicts, and the diagnosis of the
first and the last model. "Watch the error fall" is this page: the nominal
model first, then the model with the effect ``lab add`` found.
"""
import os

from ev3bike.lab.compare import FREE_RUN_NOTE, compare
from ev3bike.lab.diagnose import diagnose


class Report(object):
    def __init__(self, path, comparisons, diagnoses, text):
        self.path = path
        self.comparisons = comparisons
        self.diagnoses = diagnoses
        self.text = text


def report(log, models, out_dir, diagnose_models="first-last"):
    """Write the report (see the module docstring); returns a :class:`Report`."""
    os.makedirs(out_dir, exist_ok=True)
    comps = [compare(log, m) for m in models]
    L = ["# Model lab report: %s" % os.path.basename(log.source), "",
         "Log: `%s`, %d ticks, %d free-riding segment(s)." % (log.source, len(log), len(log.segments())), "",
         "> " + FREE_RUN_NOTE, ""]
    for w in log.warnings:
        L.append("- log: %s" % w)
    L += ["", "## Fit (%) of the k-step-ahead prediction", ""]
    head = "| model | " + " | ".join("%s k=%d" % (ch, k) for k in comps[0].horizons for ch in ("steer", "gyro")) + " |"
    L += [head, "|" + "---|" * (1 + 2 * len(comps[0].horizons))]
    for c in comps:
        L.append("| %s | " % c.model.name + " | ".join("%.1f" % c.fit[k][j] for k in c.horizons for j in (0, 1)) + " |")
    L += ["", "k = 1 is the one-step prediction (the innovations); k = 10 is 100 ms ahead.", "",
          "## Residual tests", "", "| model | steer whiteness | gyro whiteness | steer vs u | gyro vs u |", "|---|---|---|---|---|"]
    for c in comps:
        cells = ["%s (p=%.2g)" % ("white" if c.whiteness[ch]["white"] else "not white", c.whiteness[ch]["p"])
                 for ch in ("steer", "gyro")]
        cells += ["%s (|r|=%.2f at lag %d)" % ("independent" if c.xcorr[ch]["independent"] else "correlated",
                                               c.xcorr[ch]["peak"], c.xcorr[ch]["peak_lag"]) for ch in ("steer", "gyro")]
        L.append("| %s | %s |" % (c.model.name, " | ".join(cells)))
    L += ["", "## Overlays and residuals", ""]
    for i, c in enumerate(comps):
        paths = c.plot(out_dir, prefix="m%d-%s" % (i, c.model.name.replace("+", "_")))
        L.append("### %s" % c.model.name)
        L.append("")
        for p in paths:
            L.append("![%s](%s)" % (os.path.basename(p), os.path.basename(p)))
        L.append("")
    picks = []
    if diagnose_models == "first-last":
        picks = [models[0]] + ([models[-1]] if len(models) > 1 else [])
    elif diagnose_models == "all":
        picks = list(models)
    diags = []
    if picks:
        L += ["## Diagnosis", ""]
    for m in picks:
        d = diagnose(log, m)
        diags.append(d)
        L += ["### %s" % m.name, "", "```", d.summary(), "```", ""]
    text = "\n".join(L)
    path = os.path.join(out_dir, "report.md")
    with open(path, "w") as f:
        f.write(text)
    return Report(path, comps, diags, text)
