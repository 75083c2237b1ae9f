"""The EV3's battery as the brick reports it (``voltage_now``).

The thesis (ch. 4) saw the bike behave differently as the battery ran down
but gives no battery figures.  This is the usual first-order equivalent
circuit of a cell (Thevenin model): an open-circuit voltage that falls with
the charge drawn, an ohmic drop, and a slower polarisation drop,

    V     = V_oc(q) - R0 I - v_p
    V_oc  = V_full - drop_v_per_ah * q,          dq/dt = I
    tau_p dv_p/dt = R_p I - v_p
    I     = I_idle + I_motor * sum(|duty_m| / 100)

So the voltage dips at once when the motors draw (a few tenths of a volt at
full drive), sags a little more over tens of seconds, and creeps down with
the charge used.  Defaults in :class:`ev3bike.sim.config.WorldConfig`: a
charged EV3 rechargeable pack (7.4 V nominal Li-ion, 2050 mAh) at 7.9 V.
"""
import math

#: the loads of this many distinct duty triples kept per pack (a ride meets a few hundred)
LOADS_KEPT = 4096


class BatteryPack:
    def __init__(self, full_v, r0_ohm, rp_ohm, tau_p_s, drop_v_per_ah, idle_a, motor_full_a):
        self.full_v = float(full_v)
        self.r0_ohm = float(r0_ohm)
        self.rp_ohm = float(rp_ohm)
        self.tau_p_s = float(tau_p_s)
        self.drop_v_per_ah = float(drop_v_per_ah)
        self.idle_a = float(idle_a)
        self.motor_full_a = float(motor_full_a)
        self.charge_ah = 0.0
        self.v_p = rp_ohm * idle_a       # at rest with the brick on
        self.current_a = idle_a
        self._duties = self._load = None   # the load of the duties last seen (they change once a tick at most)
        self._loads = {}                   # load_a of the duties seen (the steer's duty changes most ticks)
        self._dt = self._decay = None      # exp(-dt / tau_p) for the step last used

    def load_a(self, duties_pct):
        return self.idle_a + self.motor_full_a * sum(abs(d) for d in duties_pct) / 100.0

    def step(self, duties_pct, dt, n=1, then=None):
        """Advance ``n`` steps of ``dt`` with the duties held: the polarisation integrated exactly over
        each step, the charge summed step by step (the same numbers as ``n`` calls of one step).
        ``then``: ``(duties, m)``, ``m`` steps more at those duties after them (a tick's steps before and
        after its steer write, in one call: the same numbers as the two calls)."""
        if dt != self._dt:
            self._dt, self._decay = dt, math.exp(-dt / self.tau_p_s)
        decay = self._decay
        charge_ah, v_p = self.charge_ah, self.v_p
        while True:
            if duties_pct != self._duties:
                # equal duties give load_a's float (their ints, or floats equal to them: exact sums within 300)
                load = self._loads.get(duties_pct)
                if load is None:
                    if len(self._loads) >= LOADS_KEPT:
                        self._loads.clear()
                    load = self._loads[duties_pct] = self.load_a(duties_pct)
                self._duties, self._load = duties_pct, load
            i = self._load
            drawn_ah = i * dt / 3600.0
            settles_v = self.rp_ohm * i
            for _ in range(n):
                charge_ah += drawn_ah
                v_p = settles_v + (v_p - settles_v) * decay
            if then is None:
                break
            (duties_pct, n), then = then, None
        self.current_a = i
        self.charge_ah, self.v_p = charge_ah, v_p

    @property
    def voltage_v(self):
        return (self.full_v - self.drop_v_per_ah * self.charge_ah
                - self.r0_ohm * self.current_a - self.v_p)
