"""Straightening the fork on the kickstand before lift-off.

The steer encoder's zero is the fork at program start; a fork turned since (by
hand, or where a ride left it in resident mode) lifts off turned, and on the
simulated bike a lift-off 6 deg off rides on, 8 deg off falls. While the stand
holds the bike in the run phase, an integer PI servo on the encoder turns the
fork back: ``-(CENTRE_PCT_PER_DEG * e + sum(e) / CENTRE_DEG_TICKS_PER_PCT)``
percent, capped at ``CENTRE_MAX_PCT`` (the sum frozen while saturated: no
wind-up), off within ``CENTRE_BAND_DEG`` (the encoder's 1 deg), the sum
restarted when the fork passes straight in one tick and at lift-off.

The kickstand goes up only with the fork within ``LIFT_STRAIGHT_DEG`` fork
degrees (the steer gear counts); a fork still off ``LIFT_WAIT_US`` after the
bike is fast enough ends the ride (a stuck fork, or a steer motor that does
not answer).

Integer arithmetic only (no FPU on the brick). Python 3.5, standard library only.
"""

#: Duty per degree off straight, plus one percent per this many degree-ticks of the summed error
#: (4 %/(deg s): the tyre's scrub and the fork's weight would hold a proportional servo ~10 deg
#: short). With the steer motor's ~12 rad/s per unit duty the crossover is ~13 rad/s, below its
#: 0.043 s lag; the integral's zero is at 2 rad/s.
CENTRE_PCT_PER_DEG = 2
CENTRE_DEG_TICKS_PER_PCT = 25
#: (a fork near its stop leans on it with ~0.03 N m of gravity and the stand's tyre scrub
#: 0.01 more: 60 % of the steer motor's 0.078 N m)
CENTRE_MAX_PCT = 60
CENTRE_BAND_DEG = 1
#: The kickstand goes up only with the fork this close to straight, in fork degrees (half the
#: 6 deg the simulated bike survives at lift-off) ...
LIFT_STRAIGHT_DEG = 3
#: ... and a fork still not straight this long after the bike is fast enough stops the ride.
LIFT_WAIT_US = 2000000


class ForkCentring(object):
    """The fork servo on the stand and the lift-off gate, in steer-encoder degrees."""

    def __init__(self, gear):
        # in encoder degrees, an int (no float on the slow ticks), never inside the servo's band
        self.straight_motor_deg = max(CENTRE_BAND_DEG + 1, int(LIFT_STRAIGHT_DEG * gear))
        self.reset()

    def reset(self):
        self.sum = 0                # summed error, degree-ticks
        self.steer_deg = 0          # the encoder at the last tick on the stand
        self.wait_since_us = None   # when the bike was first fast enough with the fork off

    def duty_pct(self, steer_deg):
        """The servo's duty for a tick on the stand in the run phase with the fork outside the band.

        The tick calls it only then (a call costs on the brick); on the other ticks on the stand
        it sets ``sum = 0`` and ``steer_deg`` itself (see :meth:`idle`, the same in a call).
        """
        if (steer_deg > 0) != (self.steer_deg > 0):
            self.sum = 0            # past straight in one tick: a fresh integral
        total = self.sum + steer_deg
        integral = total // CENTRE_DEG_TICKS_PER_PCT if total >= 0 else -(-total // CENTRE_DEG_TICKS_PER_PCT)
        pct = -(CENTRE_PCT_PER_DEG * steer_deg + integral)
        self.steer_deg = steer_deg
        if pct > CENTRE_MAX_PCT:
            return CENTRE_MAX_PCT   # saturated: the sum stays (no wind-up)
        if pct < -CENTRE_MAX_PCT:
            return -CENTRE_MAX_PCT
        self.sum = total
        return pct

    def idle(self, steer_deg):
        """A tick on the stand with the servo off (within the band, or not the run phase)."""
        self.sum = 0
        self.steer_deg = steer_deg

    def straight(self):
        """The fork, at the last tick on the stand, is straight enough to lift off."""
        return -self.straight_motor_deg <= self.steer_deg <= self.straight_motor_deg

    def lifted(self):
        """Lift-off: the servo is done, its integral and wait start afresh next time."""
        self.wait_since_us = None
        self.sum = 0

    def waited_too_long(self, t_us):
        """Fast enough to lift off but not straight at ``t_us``: True once that has lasted ``LIFT_WAIT_US``."""
        if self.wait_since_us is None:
            self.wait_since_us = t_us
            return False
        return t_us - self.wait_since_us > LIFT_WAIT_US
