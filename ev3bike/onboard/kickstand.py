"""The kickstand: a large motor that presses a foot on the ground or lifts it (thesis 3.2).

States: ``DOWN`` (pressed on the ground, stalled), ``RAISING``, ``UP``, ``LOWERING``.
Raising and lowering are a constant duty (``kick_down_pct``, the sign gives the
direction) until the encoder says the stand got there: ``kick_up_deg`` above the
calibrated zero, or no encoder change for ``kick_stall_ticks`` ticks (a stall:
the foot is on the ground, or the stand at its stop).

The calibration measures the zero (the encoder with the foot pressed down);
from then on the stand counts as down the moment it is back within
``GROUND_DEG`` of it, not a stall later (a ride balancing on a held lean in
those ticks, at a stop's low speed, turns the steer into its stop: the lqrd
steer gain changes sign below about 0.5 m/s, docs/design.md).

Duties are written only when they change (a sysfs write costs ~1 ms).
Python 3.5, standard library only.
"""

DOWN, RAISING, UP, LOWERING = "down", "raising", "up", "lowering"

#: Within this many degrees of its calibrated zero the kickstand is on the ground
#: (a few encoder degrees of play and plastic between the motor and the foot).
GROUND_DEG = 3


class KickstandControl(object):
    """The kickstand motor's state machine on a :class:`ev3bike.hal.interface.Hardware`."""

    def __init__(self, hw, up_deg, pct, stall_ticks):
        self.hw = hw
        self.up_deg = up_deg
        self.pct = pct
        self.stall_ticks = stall_ticks
        #: called as ``listener(off_ground)`` when the foot leaves the ground (True) or is back
        #: on it (False): the ride counts its balancing time there, not in every tick
        self.listener = None
        self.reset()

    def reset(self):
        """As at program start: lowering (until a stall says it is down), zero unknown, no duty sent."""
        self.state = LOWERING
        self.cmd = None             # the duty last written, None before the first
        self.deg = 0                # the encoder, read while the stand moves
        self.last_deg = None
        self.change_tick = 0        # the tick the encoder last changed (or the state)
        self.zero = 0
        self.zero_known = False
        self.settled_tick = None    # the tick it last came down

    def _duty(self, pct):
        if pct != self.cmd:
            self.hw.set_kick_pct(pct)
            self.cmd = pct

    def go(self, state, k):
        """Enter ``state`` at tick ``k``, with its duty: up for RAISING, held for UP, down otherwise.

        Up, the motor is stopped with ``hold`` (the driver's position loop keeps the
        foot clear of the ground): duty 0 would leave it driven at PWM 0, which is
        neither held nor free (``Hardware.stop_motor``). ``cmd`` logs it as 0.
        """
        if self.state == DOWN and state != DOWN and self.listener is not None:
            self.listener(True)
        self.state = state
        self.change_tick = k
        if state == RAISING:
            self._duty(self.pct)
        elif state == UP:
            if self.cmd != 0:
                self.hw.stop_motor("kickstand", "hold")
                self.cmd = 0
        else:
            self._duty(-self.pct)

    def lower(self, k):
        """Start lowering unless it is down already."""
        if self.state != DOWN:
            self.go(LOWERING, k)

    def read(self, k):
        """Read the encoder at tick ``k`` and move on: lowered -> DOWN, raised -> UP."""
        deg = self.hw.kick_deg()
        self.deg = deg
        if deg != self.last_deg:
            self.last_deg = deg
            self.change_tick = k
        stalled = k - self.change_tick >= self.stall_ticks
        grounded = self.zero_known and deg - self.zero <= GROUND_DEG
        if self.state == LOWERING and (stalled or grounded):
            self.state = DOWN
            self.settled_tick = k
            if self.listener is not None:
                self.listener(False)
        elif self.state == RAISING and (deg - self.zero >= self.up_deg or stalled):
            self.go(UP, k)

    def calibrated(self):
        """The foot is pressed down now: its encoder reading is the zero from here on."""
        self.zero = self.deg
        self.zero_known = True
