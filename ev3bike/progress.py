"""A progress bar on a terminal, nothing when the output is piped or a file.

``bar = Progress(total, "diagnose")``; ``bar.step("deadzone")`` before each of ``total``
steps; ``bar.done()`` at the end. It draws on standard error, over one line (``\\r``),
and only when that stream is a terminal: a log of the command's output stays clean.
"""
import sys
import time

WIDTH = 24


class Progress(object):
    def __init__(self, total, label, stream=None):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.shown = bool(isatty and isatty())
        self.n = 0
        self.start = time.monotonic()

    def step(self, what=""):
        """Step ``n + 1`` of ``total`` begins (``what`` names it)."""
        self.n += 1
        if not self.shown:
            return
        done = min(self.n - 1, self.total)
        filled = int(round(WIDTH * done / float(self.total)))
        self.stream.write("\r%s [%s%s] %d/%d %-16s %5.1f s" % (self.label, "#" * filled, "." * (WIDTH - filled),
                                                             done, self.total, what[:16],
                                                             time.monotonic() - self.start))
        self.stream.flush()

    def __call__(self, what=""):
        self.step(what)

    def done(self):
        """Clear the bar's line (the command's own output follows)."""
        if self.shown:
            self.stream.write("\r" + " " * (len(self.label) + WIDTH + 40) + "\r")
            self.stream.flush()
