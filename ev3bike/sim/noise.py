"""Band-limited white noise, as Simulink's block of that name makes it.

The thesis's simulation (appendix A) feeds its sensors and torque inputs with
Simulink's *Band-Limited White Noise*: a fresh Gaussian sample every
``hold_s`` seconds, held constant in between, with

    variance = power / hold_s                                   (appendix-a.m)

so that its power spectral density matches white noise of that ``power`` over
the band the samples resolve.  ``varGyro = WN_power / WN_Ts = 1.5e-6 / 0.03``
and ``varTdelta = pr_delta / Ts = 1e-7 / 0.01`` are this formula.

The samples are a function of simulated time only (sample ``n`` covers
``[n hold_s, (n+1) hold_s)``), never of how often somebody reads them, so a
run is the same whether a sensor is read every tick or every tenth.
"""
import math

import numpy as np


class HeldNoise:
    """Zero-mean Gaussian noise of ``variance`` per sample, held for ``hold_s``.

    ``channels`` independent channels share one generator.  ``value(t)``
    returns the sample covering time ``t``; time must not go backwards by more
    than one sample (the world only moves forward).
    """

    #: samples drawn at once: one generator call per block instead of one per sample (numpy's
    #: Generator fills a block with the same numbers, in the same order, as one call per sample)
    BLOCK = 128

    def __init__(self, rng, variance, hold_s, channels=1):
        if hold_s <= 0:
            raise ValueError("hold_s must be positive, got %r" % (hold_s,))
        if variance < 0:
            raise ValueError("variance must be >= 0, got %r" % (variance,))
        self.rng = rng
        self.std = math.sqrt(variance)
        self.hold_s = float(hold_s)
        self.channels = int(channels)
        self._index = -1
        self._sample = np.zeros(self.channels)     # None: the block's row _row, made an array when value() asks
        self._row = 0
        self._floats = (0.0,) * self.channels
        self._block = None
        self._block_start = 0           # the sample index of the block's first row

    @classmethod
    def from_power(cls, rng, power, hold_s, channels=1):
        """Simulink's parameters: noise ``power`` (PSD height) and sample time."""
        return cls(rng, power / hold_s, hold_s, channels)

    def value(self, t):
        """The held sample at time ``t`` (an array of ``channels`` floats)."""
        self._seek(t)
        if self._sample is None:
            self._sample = self._block[self._row]
        return self._sample

    def floats(self, t):
        """:meth:`value` as a tuple of Python floats (for loops that do plain float arithmetic)."""
        index = math.floor(t / self.hold_s + 1e-9)         # as _seek, without its call
        if index != self._index:
            row = index - self._block_start
            if index > self._index >= 0 and row < self.BLOCK and self._block is not None:
                # the next sample in the block drawn (the simulated bike's reads, twice a tick): _seek's
                # last lines (the array's row only made where value() asks: a numpy index cost most of this)
                self._index, self._row, self._sample, self._floats = index, row, None, self._block_floats[row]
            else:
                self._seek(t)
        return self._floats

    def changes_from(self):
        """A time (s) before which :meth:`floats` keeps returning the current sample: a little under
        the next sample's start (by 2e-9 of a hold: :meth:`floats`'s index takes 1e-9 of tolerance),
        so that a loop may skip asking before then and get the same numbers."""
        return (self._index + 1 - 2e-9) * self.hold_s

    def _seek(self, t):
        # A tiny tolerance so t = n * hold_s computed in floating point lands in sample n.
        index = math.floor(t / self.hold_s + 1e-9)         # an int (math.floor of a float)
        if index == self._index:
            return
        if index < self._index:
            raise ValueError("noise read at t=%r, before its current sample" % (t,))
        self._index = index
        if self.std == 0.0:
            self._sample = np.zeros(self.channels)
            self._floats = (0.0,) * self.channels
            return
        # Sample n is the generator's n-th draw whatever the read pattern: the blocks
        # skipped over are drawn too, so the stream stays the same.
        row = index - self._block_start
        if self._block is None or row >= self.BLOCK:
            first = 0 if self._block is None else self._block_start + self.BLOCK
            skipped = (index - first) // self.BLOCK
            if skipped:
                self.rng.standard_normal((skipped * self.BLOCK, self.channels))
            self._block_start = first + skipped * self.BLOCK
            self._block = self.std * self.rng.standard_normal((self.BLOCK, self.channels))
            self._block_floats = [tuple(r) for r in self._block.tolist()]
            row = index - self._block_start
        self._row, self._sample = row, None
        self._floats = self._block_floats[row]
