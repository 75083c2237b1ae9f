"""Dither added to the steer command for identification runs.

A closed-loop run without excitation cannot separate the plant from the
controller (the input is a function of the output); a small independent signal
added to ``u`` makes the data informative. Two kinds, from the gains file's
``excitation`` section:

- ``prbs``: a pseudo-random binary sequence, ``+amplitude`` or ``-amplitude``,
  held for ``period_ticks`` ticks. The bits come from a 31-bit maximal-length
  linear-feedback shift register (taps 31 and 28, polynomial x^31 + x^28 + 1),
  seeded with ``seed``: the same file gives the same sequence.
- ``chirp``: ``amplitude * sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)))`` for
  ``0 <= t < T = duration_s``, then zero. The phase is a 32-bit integer
  accumulator whose increment grows by a constant each tick, and the sine comes
  from a 1024-entry integer table (the table's step, 1/1024 of a cycle, bounds
  the error by 2 pi / 1024 = 0.61 % of ``amplitude``).

Both return integer parts per million of duty (``exc_ppm`` in the log): the
tick does integer arithmetic only and one float multiplication to add it to u.

Python 3.5, standard library only.
"""
import math

_TABLE_BITS = 10
_PHASE_BITS = 32
_PHASE_MASK = (1 << _PHASE_BITS) - 1
_SHIFT = _PHASE_BITS - _TABLE_BITS


class NoExcitation(object):
    kind = "none"

    def next_ppm(self):
        return 0


class Prbs(object):
    """``+-amplitude`` from a 31-bit LFSR (x^31 + x^28 + 1), a new bit every ``period_ticks``."""

    kind = "prbs"

    def __init__(self, amplitude, period_ticks, seed):
        if not 1 <= seed < (1 << 31):
            raise ValueError("seed must be in [1, 2^31 - 1]")
        self.amplitude_ppm = int(round(amplitude * 1e6))
        self.period_ticks = period_ticks
        self.state = seed
        self.count = 0
        self.value = 0
        self._shift()

    def _shift(self):
        s = self.state
        bit = ((s >> 30) ^ (s >> 27)) & 1
        self.state = ((s << 1) | bit) & 0x7FFFFFFF
        self.value = self.amplitude_ppm if bit else -self.amplitude_ppm

    def next_ppm(self):
        if self.count == self.period_ticks:
            self.count = 0
            self._shift()
        self.count += 1
        return self.value


class Chirp(object):
    """Linear chirp from ``f0_hz`` to ``f1_hz`` over ``duration_s``, integer phase and sine table."""

    kind = "chirp"

    def __init__(self, amplitude, f0_hz, f1_hz, duration_s, sample_time_s):
        a = amplitude * 1e6
        n = 1 << _TABLE_BITS
        self.table = [int(round(a * math.sin(2.0 * math.pi * i / n))) for i in range(n)]
        scale = float(1 << _PHASE_BITS)
        # phase[k] = sum_{m<k} inc[m] with inc[m] = f0 Ts + d (m + 1/2), d = (f1 - f0) Ts^2 / T
        # (cycles per tick), which sums to exactly f0 t + (f1 - f0) t^2 / (2 T) at t = k Ts.
        d = (f1_hz - f0_hz) * sample_time_s * sample_time_s / duration_s
        self.inc = int(round((f0_hz * sample_time_s + 0.5 * d) * scale))
        self.dinc = int(round(d * scale))
        self.ticks_left = int(round(duration_s / sample_time_s))
        self.phase = 0

    def next_ppm(self):
        if self.ticks_left <= 0:
            return 0
        self.ticks_left -= 1
        value = self.table[self.phase >> _SHIFT]
        self.phase = (self.phase + self.inc) & _PHASE_MASK
        self.inc += self.dinc
        return value


def make_excitation(config, sample_time_s):
    """The excitation source for a validated ``excitation`` section."""
    kind = config["kind"]
    if kind == "none":
        return NoExcitation()
    if kind == "prbs":
        return Prbs(config["amplitude"], config["period_ticks"], config["seed"])
    if kind == "chirp":
        return Chirp(config["amplitude"], config["f0_hz"], config["f1_hz"], config["duration_s"],
                     sample_time_s)
    raise ValueError("unknown excitation kind %r" % (kind,))
