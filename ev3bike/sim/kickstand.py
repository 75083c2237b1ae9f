"""The kickstand and its motor.

Thesis 1.1 and 3.2: a large motor swings the kickstand; pressed down (duty
20 until it stops) it holds the bike standing upright for the gyro's
calibration and the start; raised 30 degrees it is clear of the ground.

Model (ours; the thesis gives no kickstand figures):

* The motor turns at a speed proportional to its duty through a first-order
  lag, ``tau dw/dt = rate_dps_per_pct * duty - w``: the EV3 large motor's
  no-load speed is about 170 rpm = 1020 deg/s at full duty (LEGO's data).
* The angle ``phi`` is measured up from where the foot touches the ground.
  Pushed down at ``phi = 0`` the motor stalls: the angle stays, the speed is
  zero (the runtime sees the encoder stop and calls it "on the ground").
  A mechanical stop ends the travel at ``max_deg``.
* While the foot is on the ground it holds the lean near ``rest_lean_rad``
  with a stiff spring-damper lean torque

      T_lean = -s(phi) (k (theta - theta_rest) + c theta_dot)

  fed to the plant's lean disturbance input.  ``s(phi)`` is the support: 1
  up to ``hold_deg``, falling linearly to 0 at ``release_deg`` (the foot
  leaves the ground), 0 above.  Up 30 degrees the kickstand does nothing.
"""
import math


class Kickstand:
    def __init__(self, initial_deg, rate_dps_per_pct, lag_s, hold_deg, release_deg,
                 max_deg, stiffness_nm_per_rad, damping_nms_per_rad, rest_lean_rad=0.0):
        if not 0 <= hold_deg < release_deg:
            raise ValueError("kickstand needs 0 <= hold_deg < release_deg")
        if lag_s <= 0:
            raise ValueError("kickstand lag must be positive")
        self.phi_deg = float(initial_deg)
        self.rate_dps_per_pct = float(rate_dps_per_pct)
        self.lag_s = float(lag_s)
        self.hold_deg = float(hold_deg)
        self.release_deg = float(release_deg)
        self.max_deg = float(max_deg)
        self.stiffness = float(stiffness_nm_per_rad)
        self.damping = float(damping_nms_per_rad)
        self.rest_lean_rad = float(rest_lean_rad)
        self._speed = 0.0               # speed_dps, the coast's steps not yet taken aside
        self.motor_deg = 0.0          # the encoder counts from where the motor started
        self.stalled = False
        self._dt = self._decay = None   # exp(-dt / lag_s) for the step last used
        # coasting steps not yet taken (step's short way: only the speed decays), at (target, decay, angle)
        self._coast, self._coast_at = 0, None

    @property
    def speed_dps(self):
        """The motor's speed, deg/s (the coast's steps held back by :meth:`step` taken first)."""
        if self._coast:
            self._settle()
        return self._speed

    @speed_dps.setter
    def speed_dps(self, value):
        self._coast = 0
        self._speed = value

    def _settle(self):
        """Take the coast's held-back steps: the speed's decay, step by step, to its fixed point at most
        (a subnormal float the decay rounds to itself; every later step gives it again)."""
        (target, decay, _), w = self._coast_at, self._speed
        if w > 0.0 and target == 0.0 and math.copysign(1.0, target) == 1.0:
            # the lag's step to a target of +0.0 from w > 0 is w * decay to the bit (w - 0.0 is w, and
            # 0.0 + y is y for y >= 0): most of a ride's coast, in a loop a third as long
            for _ in range(self._coast):
                w1 = w * decay
                if w1 == w:
                    break
                w = w1
        else:
            for _ in range(self._coast):
                w1 = target + (w - target) * decay
                if w1 == w:     # equal floats: each later step gives w1 again (a zero's sign too: f(+0) is f(-0))
                    w = w1
                    break
                w = w1
        self._coast, self._speed = 0, w

    def step(self, duty_pct, dt, n=1):
        """Advance ``n`` steps of ``dt`` with the duty held (the lag integrated exactly over each)."""
        target = self.rate_dps_per_pct * duty_pct
        if dt != self._dt:
            self._dt, self._decay = dt, math.exp(-dt / self.lag_s)
        decay, lag, top = self._decay, self.lag_s, self.max_deg
        phi0 = self.phi_deg
        if self._coast:
            if n and self._coast_at == (target, decay, phi0):
                # coasting on (below): the same short way holds for a slower speed at the same duty
                self._coast += n
                self.motor_deg, self.stalled = self.motor_deg + 0.0, False
                return
            self._settle()
        # the motor's state in locals over the steps (each step's arithmetic as one step's), written back after
        w0 = self._speed                    # one statement each: a tuple built and unpacked costs more
        motor = self.motor_deg
        stalled = self.stalled
        if (n and target == 0.0 and w0 >= 0.0 and 0.0 < phi0 < top
                and phi0 + (target * dt + (w0 - target) * lag * (1.0 - decay)) == phi0):
            # Coasting up with no duty, the angle too still for a step to move it (its float): the speed
            # only decays, each later step's dphi is no larger (w0 >= 0 shrinks, every rounded operation
            # is monotonic), so the angle stays put, nothing stalls and the encoder adds 0.0 (a -0.0 it
            # held becomes 0.0, as in the loop). The loop's floats, at a third of its cost: most of a
            # sweep ride's kickstand steps are these (~40 s on, the speed is a subnormal float the decay rounds to itself).
            # The speed's steps are held back until it is read or another step comes (_settle): nothing
            # else depends on them here.
            self._coast, self._coast_at = n, (target, decay, phi0)
            self.motor_deg, self.stalled = motor + 0.0, False
            return
        if (n and target < 0.0 and phi0 == 0.0 and w0 == 0.0
                and target * dt + (w0 - target) * lag * (1.0 - decay) < 0.0):
            # Pressed on the ground at rest (the calibration's stand): each step starts from the same
            # 0.0, 0.0 and stalls there again (its dphi < 0, stays_put's), the encoder adds 0.0: the
            # loop's floats without it.
            self._speed, self.phi_deg, self.motor_deg, self.stalled = 0.0, 0.0, motor + 0.0, True
            return
        for _ in range(n):
            w1 = target + (w0 - target) * decay
            dphi = target * dt + (w0 - target) * lag * (1.0 - decay)
            phi = phi0 + dphi
            stalled = False
            if phi <= 0.0 and dphi < 0.0:
                phi, w1 = 0.0, 0.0
                stalled = True
            elif phi >= top and dphi > 0.0:
                phi, w1 = top, 0.0
                stalled = True
            motor += phi - phi0
            phi0, w0 = phi, w1
        self._speed = w0
        self.phi_deg = phi0
        self.motor_deg = motor
        self.stalled = stalled

    def stays_clear(self, duty_pct):
        """Whether the foot stays off the ground (support 0) over any steps at this duty: it is clear now
        and neither the duty nor the motor's speed turns it down (both >= 0: the angle can only grow)."""
        return self.put_support(duty_pct) == 0.0

    def stays_put(self, duty_pct):
        """Whether its support stays as it is now over any steps at this duty: clear and staying so
        (:meth:`stays_clear`), or pressed on the ground at rest (angle 0, speed 0) with the duty
        pushing down or off. A step there computes ``dphi = target (dt - lag (1 - decay)) <= 0``
        (``1 - exp(-x) < x``), so the angle stays 0 and the speed 0: only the stall flag is set."""
        return self.put_support(duty_pct) is not None

    def put_support(self, duty_pct):
        """:attr:`support` where it stays as it is over any steps at this duty (:meth:`stays_put`), else
        None: 0.0 clear of the ground and staying so (the angle at least ``release_deg`` and neither the
        duty nor the speed turning it down: it can only grow), 1.0 pressed on it at rest (``hold_deg``
        >= 0). The world's look each call, in one call where it took three."""
        phi = self.phi_deg
        # (the coast's held-back steps keep a speed >= 0 so, and one at 0 stays 0: _speed as it is)
        if phi >= self.release_deg and duty_pct >= 0 and self._speed >= 0.0:
            return 0.0
        if phi == 0.0 and self._speed == 0.0 and duty_pct <= 0:
            return 1.0
        return None

    @property
    def support(self):
        """How much the kickstand carries the bike: 1 on the ground, 0 clear of it."""
        if self.phi_deg <= self.hold_deg:
            return 1.0
        if self.phi_deg >= self.release_deg:
            return 0.0
        return (self.release_deg - self.phi_deg) / (self.release_deg - self.hold_deg)

    def lean_torque_nm(self, lean_rad, lean_rate_rps):
        """The support's lean torque (N m, the module docstring's ``T_lean``) at this lean and lean rate.
        :meth:`lean_torque_of`'s functions write the same expression: change them with it (the tests pin
        each to the formula)."""
        s = self.support
        if s == 0.0:
            return 0.0
        return -s * (self.stiffness * (lean_rad - self.rest_lean_rad)
                     + self.damping * lean_rate_rps)

    def lean_torque_of(self, supports=None):
        """:meth:`lean_torque_nm` as a function of ``(lean_rad, lean_rate_rps)`` for a run of substeps (the
        world's): at the support as it is now (``supports`` None: the stand staying put), or its ``i``-th
        call at ``supports[i]`` (:meth:`supports_ahead`: the stand moving; called once a substep, in order,
        as ``Plant.step_floats``' torques are). The support and constants looked up once, where each
        call's lookups were most of its cost; the same expression, so the same floats (``-s`` is one
        float; tests/sim/test_parts.py pins each to the formula). Not the one-by-one substeps' (a
        function made each call cost them more than it saved); two functions, where the held support's
        taking its support from an iterator cost ~0.7 k instructions a call more."""
        stiffness, damping, rest = self.stiffness, self.damping, self.rest_lean_rad
        if supports is not None:
            support_of = iter(supports).__next__

            def lean_torque_nm(lean_rad, lean_rate_rps):
                s = support_of()
                if s == 0.0:
                    return 0.0
                return -s * (stiffness * (lean_rad - rest) + damping * lean_rate_rps)
            return lean_torque_nm
        s = self.support
        if s == 0.0:
            return _no_lean_torque
        minus_s = -s

        def held_lean_torque_nm(lean_rad, lean_rate_rps):
            return minus_s * (stiffness * (lean_rad - rest) + damping * lean_rate_rps)
        return held_lean_torque_nm

    def supports_ahead(self, duty_pct, dt, n):
        """The support after each of the next ``n`` steps of ``dt`` at this duty, each stepped as
        :meth:`step` steps one; the kickstand itself is left as it is."""
        now = self.speed_dps, self.phi_deg, self.motor_deg, self.stalled
        supports = []
        for _ in range(n):
            self.step(duty_pct, dt)
            supports.append(self.support)
        self.speed_dps, self.phi_deg, self.motor_deg, self.stalled = now
        return supports


def _no_lean_torque(lean_rad, lean_rate_rps):
    """The lean torque of a kickstand clear of the ground."""
    return 0.0
