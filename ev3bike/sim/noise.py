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
        self._sample = np.zeros(self.channels)

    @classmethod
    def from_power(cls, rng, power, hold_s, channels=1):
        """Simulink's parameters: noise ``power`` (PSD height) and sample time."""
        return cls(rng, power / hold_s, hold_s, channels)

    def value(self, t):
        """The held sample at time ``t`` (an array of ``channels`` floats)."""
        # A tiny tolerance so t = n * hold_s computed in floating point lands in sample n.
        index = int(math.floor(t / self.hold_s + 1e-9))
        if index < self._index:
            raise ValueError("noise read at t=%r, before its current sample" % (t,))
        if index != self._index:
            if self.std == 0.0:
                self._sample = np.zeros(self.channels)
            else:
                # Draw every skipped sample too: the stream stays the same
                # whatever the read pattern.
                skipped = index - self._index - 1
                if skipped:
                    self.rng.standard_normal((skipped, self.channels))
                self._sample = self.std * self.rng.standard_normal(self.channels)
            self._index = index
        return self._sample
