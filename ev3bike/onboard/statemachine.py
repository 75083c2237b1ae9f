"""One ride: calibrate -> run -> stop (thesis 3.2), every threshold from the gains file.

**calibrate** (``machine.calibrate_s``): the kickstand is pressed down with
``kick_down_pct`` until it stalls (its encoder unchanged for
``kick_stall_ticks`` ticks); from then on the gyro readings are averaged into
the gyro offset; the kickstand position at the end is its zero. No stall (or
fewer than ``kick_stall_ticks`` samples after it) is a failed calibration: the
bike never drives.

**run**: the drive runs at ``drive_pct``; the kickstand goes up ``kick_up_deg``
once the speed passes ``kick_up_speed_mps`` and down again below
``kick_down_speed_mps`` (hysteresis). While the kickstand is off the ground
(raising, up, lowering) every tick the LQR on the Kalman estimate drives the
steer (:mod:`.controller`, :mod:`.estimator`), the steer motor is cut while
``|delta| > steer_cutoff_deg``, and the optional dither is added
(:mod:`.excitation`). An obstacle closer than ``obstacle_cm`` or the time
limit ends the run.

While the kickstand is on the ground the LQR is off and the estimator
waits: the stand holds the lean, so the lean feedback the controller expects
never comes, and at low speed the scheduled gain's steer term (``K[1] < 0``
below about 0.5 m/s in gains/default.yaml) would turn the fork into its stop.
At lift-off the estimate starts from the bike as the stand held it: upright,
still, the fork at its measured angle, ``x = [0, delta, 0, 0]``. (On the simulated
bike half the seeds fell at lift-off when the LQR ran on the stand, as the
thesis's Simulink scheme does: ``tests/sim/test_closed_loop.py``.)
The fork must be near straight then; a turned fork is brought straight on the
stand first (:mod:`.forkcentring`), and a fork not straight for ``LIFT_WAIT_US``
while the bike is fast enough ends the ride at once (drive cut, as at an
obstacle), stop reason ``steer_not_straight`` (a fault, exit status 1).

**stop**, controlled (obstacle, time limit, the Back button): the kickstand goes
down and the steer keeps balancing until the kickstand is on the ground; then
every motor is off. At the time limit and on Back the drive duty ramps to zero
over ``stop_ramp_s``; at an obstacle it is cut at once (stopped with ``brake``):
seen at ``obstacle_cm`` (40 cm), a 1 s ramp plus the drive's lag would roll the
bike about 0.4 m, into the obstacle. Back while calibrating ends the ride before
the drive starts.

Every "off" is a stop action, never duty 0 (on ev3dev duty 0 drives the motor at
PWM 0, ``Hardware.stop_motor``), taken once when its state begins: the steer
``coast`` when cut, idle on the kickstand or in an emergency; the drive
``brake``; the kickstand ``hold`` when up (:mod:`.kickstand`).

Each row's ``steer_latency_us`` is the time from the tick's start (the gyro read
is its first act) to the end of the steer write: one clock read and three float
operations, only when a duty is written. A law scheduled on it
(``controller.kind: lqr_current_by_latency``) gets the drive slot's figure, after the
write, with the schedule's step, and moves its constants to the filtered latency
(:class:`ev3bike.onboard.laws.lqr_current_by_latency.MeasuredLatency`).
**stop**, emergency (a fall: ``|theta| > fall_lean_deg`` with the kickstand
up; a non-finite estimate; ``overrun_limit`` overruns in a row; SIGINT,
SIGTERM, SIGHUP or SIGQUIT; a failed calibration): steer and drive off at once, the kickstand
pressed down until it stalls (at most ``calibrate_s``), then every motor off.
An exception out of the tick (a device lost, an ``OSError``, a bug) leaves the
loop: steer and drive are zeroed, the kickstand is pressed down where it still
answers, and ``stop_all`` runs in any case.

Speed is measured from the drive encoder every ``slow_read_every`` ticks
(:mod:`.speedmeter`); the ultrasonic and battery are read in the next two
slots and the kickstand encoder (:mod:`.kickstand`), while it moves, in the
others. The balancing path of the tick stays inline in :meth:`Ride._tick`:
it is the brick's hot path, where every call costs.

Python 3.5, standard library only.
"""
import math
import time

from ev3bike import __version__
from ev3bike.errors import UserError
from ev3bike.hal.interface import DeviceLost
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.estimator import KalmanPredictor
from ev3bike.onboard.excitation import NoExcitation, make_excitation
from ev3bike.onboard.forkcentring import CENTRE_BAND_DEG, ForkCentring
from ev3bike.onboard.gains import Plain
from ev3bike.onboard.kickstand import DOWN, LOWERING, RAISING, KickstandControl
from ev3bike.onboard.log import ROW_FORMAT, LogWriter, pairs
from ev3bike.onboard.loop import SLOT_BATTERY, SLOT_DIST, SLOT_DRIVE, SLOT_FREE, RateKeeper
from ev3bike.onboard.speedmeter import SpeedMeter

CALIBRATE, RUN, STOP = "calibrate", "run", "stop"

#: Stop reasons that are not faults (exit status 0).
NORMAL_REASONS = ("obstacle", "time_limit", "back")

#: The stop request of the Back button (ev3bike.onboard.buttons): a controlled stop, not an emergency.
BACK = "back"
#: How a motor that is off is stopped (Hardware.stop_motor): duty 0 in run-direct is not off.
#: The steer coasts (an idle or cut steer must not fight the fork), the drive brakes (stop rolling).
COAST, BRAKE = "coast", "brake"

_RAD_PER_DEG = math.pi / 180.0

class StopRequest(object):
    """Set ``reason`` (from a signal handler, say) and the ride stops at the next tick."""

    def __init__(self):
        self.reason = None


class RideResult(Plain):
    """What a ride did: ``reason``, ``fault`` (bool), ``duration_s``, ``peak_lean_deg``,
    ``peak_steer_deg``, ``log_path``, ``calibration`` (dict or None), ``loop`` (dict),
    ``balancing_s`` (time with the kickstand off the ground), ``balancing_mps`` (the mean
    speed over it, from the drive encoder; None when it never lifted), ``gains_path``."""


class Ride(object):
    """One calibrate -> run -> stop on an opened :class:`ev3bike.hal.interface.Hardware`."""

    #: the law's filter of the measured steer latency, for a law scheduled on it (else None, the class's: the
    #: other laws' rides keep the instance's attributes as they were, and with them the tick's lookups)
    _latency = None

    def __init__(self, hw, gains, log_dir, time_limit_s="gains", stop_request=None,
                 header_extra=(), telemetry=None):
        self.hw = hw
        self.gains = gains
        self.log_dir = log_dir
        m = gains.machine
        self.m = m
        self.time_limit_s = m.time_limit_s if time_limit_s == "gains" else time_limit_s
        self.stop_request = stop_request or StopRequest()
        self.header_extra = list(header_extra)
        #: an :class:`ev3bike.onboard.telemetry.Sender`: the log's lines also go there (docs/telemetry.md)
        self.telemetry = telemetry
        ts = gains.sample_time_s
        self.ts = ts
        hwc = gains.hardware
        self.gear = hwc["steer"]["gear"]
        self.steer_rad_per_deg = _RAD_PER_DEG / self.gear
        self.n_slow = m.slow_read_every
        # Phase timings in integer microseconds of the ride's clock (not tick counts: a
        # ride with overruns still calibrates for calibrate_s).
        self.period_us = int(round(ts * 1e6))
        self.calib_us = int(round(m.calibrate_s * 1e6))
        self.limit_us = None if not self.time_limit_s else int(round(self.time_limit_s * 1e6))
        self.ramp_us = int(round(m.stop_ramp_s * 1e6))
        self.kick_timeout_us = self.calib_us
        self.obstacle_mm = int(round(m.obstacle_cm * 10.0))
        self.fall_rad = m.fall_lean_deg * _RAD_PER_DEG
        self.kick = KickstandControl(hw, m.kick_up_deg, m.kick_down_pct, m.kick_stall_ticks)
        self.kick.listener = self._foot
        self.fork = ForkCentring(self.gear)
        self.estimator = KalmanPredictor(gains.schedule, gains.output_matrix)
        self.controller = SteerController(gains.schedule, m.steer_cutoff_deg, self.gear,
                                          compensation=getattr(gains, "controller", None),
                                          output_matrix=gains.output_matrix)
        # a law scheduled on the measured steer latency (lqr_current_by_latency): at every drive slot, after the
        # write, that tick's latency_us goes to the law's filter in the schedule's block (its speed meter gives a
        # speed at every read, so the block runs); for the other laws that block and every tick are as they were
        # (no attribute, no module name more: the tick's lookups stay as they were)
        measured = getattr(self.controller.law, "MeasuredLatency", None)
        if measured is None:
            self.speed = SpeedMeter(hwc["drive"]["wheel_radius_m"])
        else:
            self._latency = measured(gains.schedule)
            self.speed = self._latency.speed_meter(hwc["drive"]["wheel_radius_m"])
        self._command = self.controller.command
        # only a law that uses this tick's readings in its command gets them before the write (chosen once:
        # the others' gyro read -> steer write stretch stays as short as it was)
        self._reads_now = getattr(self.controller.law, "READS_NOW", False)
        self._update = self.estimator.update
        if self.controller.compensated:
            # the predictor takes the law's duty, not the dead-zone / friction compensated one
            self._update = self.controller.feeding(self.estimator.update)
        self.run_end_us = None
        self.phase_us = 0
        self.excitation = NoExcitation()
        self._exc_next = self.excitation.next_ppm
        self._has_exc = False
        self.log = None

    # -- helpers that write only on change (a sysfs write costs ~1 ms) ------
    def _drive(self, pct):
        if pct != self.drive_pct:
            if pct:
                self.hw.set_drive_pct(pct)
            else:
                self.hw.stop_motor("drive", BRAKE)     # off: the bike stops rolling (duty 0 is not off)
            self.drive_pct = pct

    def _header(self):
        g = self.gains
        head = [("version", "ev3bike " + __version__), ("backend", self.hw.name)]
        try:
            described = self.hw.describe() or {}
        except Exception as exc:  # a header must not stop a ride
            described = {"describe_error": repr(exc)}
        for key in sorted(described):
            if key == "backend" and described[key] == self.hw.name:
                continue
            head.append(("backend." + str(key), described[key]))
        head += [("gains", g.path), ("gains_sha256", g.sha256),
                 # quoted where a value has a space (params="my bike.yaml"): log.parse_pairs reads it back
                 ("gains_provenance", pairs((k, g.provenance[k]) for k in sorted(g.provenance)
                                            if not isinstance(g.provenance[k], (list, dict)))),
                 ("sample_time_s", repr(self.ts)),
                 ("excitation", pairs((k, g.excitation[k]) for k in sorted(g.excitation))),
                 ("time_limit_s", repr(self.time_limit_s)),
                 ("start", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))]
        return head + self.header_extra

    # -- the ride ----------------------------------------------------------
    def run(self):
        """Ride once; return :class:`RideResult`. Every motor is off when it returns or raises."""
        hw = self.hw
        try:
            if self.telemetry is not None:
                self.log = self.telemetry.open_log(self.log_dir, self._header())
            else:
                self.log = LogWriter.create(self.log_dir, self._header())
        except OSError as exc:      # before any motor moves
            raise UserError("log directory %s: %s" % (self.log_dir, exc.strerror or exc))
        # The log's row buffer, bound once: the tick does LogWriter.row's work inline (a Python call
        # fewer per tick), and also flushes once a second of the ride's clock.
        self._rows = self.log.rows
        self.flush_due_us = 1000000
        self.keeper = RateKeeper(hw, self.ts, self.m.overrun_limit)
        self.phase = CALIBRATE
        self.reason = None
        self.detail = ""
        self.fault = False
        self.emergency = False
        self.calibration = None
        self.steer_pct = 0
        self.steer_off = True       # stopped (coast) rather than driven at duty 0
        self._now = hw.now
        self.drive_pct = None
        self.kick.reset()
        self.fork.reset()
        self.speed.reset()
        self.gyro_sum = 0
        self.gyro_n = 0
        self.gyro_offset = 0.0
        self.dist_mm = 2550
        self.battery_mv = 0
        self.peak_theta_urad = 0
        self.peak_steer_deg = 0
        self.t_us = 0
        self.balance_us = 0
        self.balance_deg = 0
        self._lifted = None         # (t_us, drive deg) when the foot left the ground
        self.phase_us = 0
        self.stop_from_pct = 0
        self.t_us = 0
        error = None
        detail = ""
        try:
            self._drive(0)
            hw.stop_motor("steer", COAST)
            self.kick.go(LOWERING, 0)
            self.keeper.start()
            self._loop()
        except KeyboardInterrupt:
            error, detail = "SIGINT", "KeyboardInterrupt"
        except DeviceLost as exc:
            error, detail = "device_lost", str(exc)
        except OSError as exc:
            error, detail = "device_lost", "%s: %s" % (type(exc).__name__, exc)
        except Exception as exc:
            error, detail = "error", "%s: %s" % (type(exc).__name__, exc)
        finally:
            if error is not None:
                self.reason, self.detail, self.fault = error, detail, True
                self._stop_outside_loop(quick=error == "SIGINT")
            hw.stop_all()
            self._close_log()
        return self._result()

    def _loop(self):
        keeper = self.keeper
        tick = self._tick
        while True:
            k = keeper.wait()
            if not tick(k):
                return
            if keeper.streak >= keeper.overrun_limit and not self.emergency:
                self._enter_emergency("overruns", "%d overruns in a row" % keeper.streak, k)

    def _tick(self, k):
        """One tick: read, decide, write, log. False when the ride is over."""
        hw = self.hw
        kick = self.kick
        self.t_us = self.keeper.t_us
        g, s = hw.gyro_steer()      # the gyro first: its read starts the tick (steer_latency_us)
        slot = k % self.n_slow
        new_speed = None
        if slot == SLOT_DRIVE:
            # the schedule's new speed (a step moved) is taken after this tick's steer write: the
            # re-interpolation costs ~10x a tick's law, and it must not delay the duty (below)
            new_speed = self.speed.update(hw.drive_deg(), self.keeper.t_start)
        elif slot == SLOT_DIST:
            self.dist_mm = hw.dist_mm()
        elif slot == SLOT_BATTERY:
            self.battery_mv = hw.battery_uv() // 1000
        elif kick.state == RAISING or kick.state == LOWERING:
            kick.read(k)
        if s > self.peak_steer_deg:
            self.peak_steer_deg = s
        elif -s > self.peak_steer_deg:
            self.peak_steer_deg = -s

        request = self.stop_request.reason
        if request is not None and not self.emergency:
            if request != BACK:
                self._enter_emergency(request, "signal", k)
            elif self.phase != STOP:
                self.detail = "the Back button"
                self._enter_stop(BACK, k)       # a controlled stop, as at the time limit

        phase = self.phase
        x = self.estimator.x
        u = 0.0
        exc_ppm = 0
        steer_pct = 0
        cut = 0
        latency_us = -1
        # x[k|k-1] must be finite (and sane) before it becomes a duty: (t - t) is 0 only for finite t.
        total = x[0] + x[1] + x[2] + x[3]
        sane = total - total == 0.0 and -1e6 < total < 1e6
        if phase == CALIBRATE:
            # the gyro offset's sums, inline (300 ticks of every ride); the phase's end: a call
            if kick.state == DOWN:
                self.gyro_sum += g
                self.gyro_n += 1
            going_on = True
            if self.t_us + self.period_us >= self.calib_us:
                self._end_calibration(k)
        elif self.emergency:
            going_on = self._emergency_tick(k)
        elif not sane:
            self._enter_emergency("nan", "non-finite state estimate %r" % (x,), k)
            going_on = self._emergency_tick(k)
        elif kick.state != DOWN and (x[0] > self.fall_rad or -x[0] > self.fall_rad):
            self._enter_emergency("fall", "lean estimate %.1f deg with the kickstand up" % (
                x[0] / _RAD_PER_DEG), k)
            going_on = self._emergency_tick(k)
        else:
            if kick.state != DOWN:
                exc_ppm = self._exc_next() if phase == RUN and self._has_exc else 0
                reads_now = self._reads_now
                if reads_now:
                    # this tick's readings as the predictor takes them: a current-estimate law uses them now
                    y_steer = s * self.steer_rad_per_deg
                    y_gyro = (g - self.gyro_offset) * _RAD_PER_DEG
                    u, steer_pct, cut = self._command(x, exc_ppm * 1e-6, s, y_steer, y_gyro)
                else:
                    u, steer_pct, cut = self._command(x, exc_ppm * 1e-6, s)
                if cut:
                    if not self.steer_off:
                        hw.stop_motor("steer", COAST)   # cut: free, not driven at duty 0
                        self.steer_off = True
                else:
                    hw.set_steer_pct(steer_pct)
                    latency_us = int((self._now() - self.keeper.t_start) * 1e6 + 0.5)
                    if self.steer_off:
                        self.steer_off = False
                if reads_now:
                    self._update(steer_pct * 0.01, y_steer, y_gyro)
                else:
                    self._update(steer_pct * 0.01, s * self.steer_rad_per_deg,
                                 (g - self.gyro_offset) * _RAD_PER_DEG)
            else:
                # The kickstand holds the lean: no balancing, but in the run phase the fork is
                # brought straight for the lift-off (.forkcentring).
                fork = self.fork
                if phase == RUN and (s > CENTRE_BAND_DEG or s < -CENTRE_BAND_DEG):
                    steer_pct = fork.duty_pct(s)
                else:
                    fork.sum = 0            # fork.idle(s), inline: the common case costs no call
                    fork.steer_deg = s
                if steer_pct:
                    if steer_pct != self.steer_pct or self.steer_off:
                        hw.set_steer_pct(steer_pct)
                        latency_us = int((self._now() - self.keeper.t_start) * 1e6 + 0.5)
                        self.steer_off = False
                elif not self.steer_off:
                    hw.stop_motor("steer", COAST)       # straight on the stand: off
                    self.steer_off = True
            self.steer_pct = steer_pct
            if phase == STOP:
                going_on = self._stop_tick(k)
            elif slot < SLOT_FREE or self.t_us >= self.run_end_us:
                # speed, distance or the clock: only these move the run's decisions
                going_on = self._run_tick(k)
            else:
                going_on = True
        self.steer_pct = steer_pct
        if new_speed is not None:
            latency = self._latency
            if latency is None:
                self.estimator.set_speed(new_speed)
                self.controller.set_speed(new_speed)
            else:
                # a law scheduled on the measured latency: this drive slot's latency, after the write, and the
                # schedule's move only if the point moved (one call on a steady slot)
                latency = latency.due(latency_us)
                if new_speed != self.controller.speed_mps or latency != self.controller.latency_s:
                    self.estimator.set_speed(new_speed, latency)
                    self.controller.set_speed(new_speed, latency)

        if sane and phase != CALIBRATE:
            e0, e1, e2, e3 = int(x[0] * 1e6), int(x[1] * 1e6), int(x[2] * 1e6), int(x[3] * 1e6)
            if e0 > self.peak_theta_urad:
                self.peak_theta_urad = e0
            elif -e0 > self.peak_theta_urad:
                self.peak_theta_urad = -e0
        else:
            e0 = e1 = e2 = e3 = 0
        keeper = self.keeper
        duration_us, late_us, t_us = keeper.done()
        if g.__class__ is not int:
            # two gyros give a float mean; the log has integers only (a NaN logs as 0)
            g = int(round(g)) if g - g == 0.0 else 0
        speed = self.speed
        # LogWriter.row, inline: one %-format of integers (no float), one append
        rows = self._rows
        rows.append(ROW_FORMAT % (
            k, t_us, phase, g, s, speed.deg, kick.deg,
            self.dist_mm, self.battery_mv, speed.mmps, steer_pct,
            self.drive_pct, kick.cmd, int(u * 1e6), exc_ppm, e0, e1, e2, e3,
            0 if kick.state == DOWN else 1, 1 if cut else 0,
            duration_us, late_us, keeper.overruns, latency_us))
        log = self.log
        if len(rows) >= log.mark:
            log.due()           # a full buffer, or (telemetry) a datagram's rows
        if t_us >= self.flush_due_us:
            # at least once a second of the ride's clock, however many ticks that was
            log.flush()
            self.flush_due_us = t_us + 1000000
        return going_on

    # -- phases ------------------------------------------------------------
    def _end_calibration(self, k):
        """The calibrate phase's last tick: the gyro offset and the kickstand's zero, then the run
        (or, unsettled, an emergency stop)."""
        if self.kick.state != DOWN or self.gyro_n < self.m.kick_stall_ticks:
            self.calibration = {"ok": False}
            self.log.comment("calibration", "failed: kickstand not settled within %s s "
                             "(samples=%d)" % (self.m.calibrate_s, self.gyro_n))
            self._enter_emergency("calibration_failed", "kickstand did not settle", k)
            return
        self.gyro_offset = self.gyro_sum / float(self.gyro_n)
        kick = self.kick
        kick.calibrated()
        self.calibration = {"ok": True, "gyro_offset_dps": self.gyro_offset,
                            "kick_zero_deg": kick.zero, "samples": self.gyro_n}
        self.log.comment("calibration", "gyro_offset_dps=%r kick_zero_deg=%d samples=%d "
                         "kick_settled_tick=%d" % (self.gyro_offset, kick.zero, self.gyro_n,
                                                   kick.settled_tick))
        self.phase = RUN
        self.phase_us = self.t_us
        self.run_end_us = self.t_us + self.limit_us if self.limit_us is not None else 1 << 62
        self.estimator.reset()
        self.excitation = make_excitation(self.gains.excitation, self.ts)
        self._exc_next = self.excitation.next_ppm
        self._has_exc = self.excitation.kind != "none"
        self._drive(self.m.drive_pct)

    def _run_tick(self, k):
        m = self.m
        v = self.speed.mmps * 0.001
        kick = self.kick
        fork = self.fork
        state = kick.state
        if state == DOWN or state == LOWERING:
            if v > m.kick_up_speed_mps and (state == LOWERING or fork.straight()):
                if state == DOWN:
                    # Lift-off: the bike stood upright and still on the kickstand, the steer motor
                    # holding the duty of this tick on the stand (off: none). A law and predictor
                    # with past duties in their state (lqr_delay) start from that duty, not from
                    # the last one they ran before the stand came down.
                    held = 0.0 if self.steer_off else self.steer_pct * 0.01
                    self.estimator.reset(held)
                    self.controller.reset(held)
                    self.estimator.x = [0.0, fork.steer_deg * self.steer_rad_per_deg, 0.0, 0.0]
                kick.go(RAISING, k)
                fork.lifted()
            elif v > m.kick_up_speed_mps:
                if fork.waited_too_long(self.t_us):
                    self.fault = True
                    self.detail = ("the fork stayed %.0f deg off straight on the kickstand: turn it straight "
                                   "by hand, or check the steer motor" % (fork.steer_deg / self.gear))
                    self._enter_stop("steer_not_straight", k)
                    return True
            else:
                fork.wait_since_us = None       # too slow to lift off anyway: the wait starts again
        elif v < m.kick_down_speed_mps:
            kick.go(LOWERING, k)
        if self.dist_mm < self.obstacle_mm:
            self._enter_stop("obstacle", k)
        elif self.t_us >= self.run_end_us:
            self._enter_stop("time_limit", k)
        return True

    def _enter_stop(self, reason, k):
        self.reason = reason
        self.phase = STOP
        self.phase_us = self.t_us
        self.stop_from_pct = self.drive_pct or 0
        if reason == "obstacle" or reason == "steer_not_straight":
            # No ramp: the obstacle is closer than the ramp would roll (module docstring); a
            # bike on its kickstand with a turned fork should not roll on either.
            self.stop_from_pct = 0
            self._drive(0)
        self.kick.lower(k)

    def _stop_tick(self, k):
        n = self.t_us - self.phase_us
        if self.ramp_us > n:
            self._drive(int(round(self.stop_from_pct * (self.ramp_us - n) / float(self.ramp_us))))
        else:
            self._drive(0)
        if self.drive_pct == 0 and self.kick.state == DOWN:
            return False
        return n < self.ramp_us + self.kick_timeout_us

    def _enter_emergency(self, reason, detail, k):
        self.reason = reason
        self.detail = detail
        self.fault = True
        self.emergency = True
        self.phase = STOP
        self.phase_us = self.t_us
        if not self.steer_off:
            self.hw.stop_motor("steer", COAST)
            self.steer_off = True
        self._drive(0)
        self.kick.lower(k)

    def _emergency_tick(self, k):
        if self.kick.state == DOWN:
            return False
        return self.t_us - self.phase_us < self.kick_timeout_us

    def _stop_outside_loop(self, quick):
        """After an exception: zero steer and drive, press the kickstand down where it still answers."""
        hw = self.hw
        for action in (lambda: hw.stop_motor("steer", COAST), lambda: hw.stop_motor("drive", BRAKE)):
            try:
                action()
            except Exception:
                pass
        if quick or self.kick.state == DOWN:
            return
        try:
            hw.set_kick_pct(-self.kick.pct)
            t = hw.now()
            end = t + self.m.calibrate_s
            last, still = None, 0
            while t < end and still < self.m.kick_stall_ticks:
                t += self.ts
                hw.sleep_until(t)
                deg = hw.kick_deg()
                still = still + 1 if deg == last else 0
                last = deg
        except Exception:
            pass

    def _close_log(self):
        if self.log is None:
            return
        stats = self.keeper.stats()
        text = "reason=%s fault=%d %s detail=%s" % (
            self.reason or "unknown", 1 if self.fault else 0,
            " ".join("%s=%d" % (k, stats[k]) for k in sorted(stats)), self.detail)
        try:
            self.log.close("end", text)
        except Exception:
            pass

    def _foot(self, off_ground):
        """The kickstand's foot left the ground or is back on it: balancing begins or ends."""
        if off_ground:
            self._lifted = (self.t_us, self.speed.deg)
        elif self._lifted is not None:
            t0, deg0 = self._lifted
            self.balance_us += self.t_us - t0
            self.balance_deg += self.speed.deg - deg0
            self._lifted = None

    def _result(self):
        if self._lifted is not None:        # it ended off the ground (a fall, a signal)
            self._foot(False)
        balance_s = self.balance_us * 1e-6
        keeper = self.keeper
        duration = (keeper.t_start - keeper.t0) if keeper.t_start is not None else 0.0
        return RideResult(
            reason=self.reason or "unknown", detail=self.detail, fault=self.fault,
            duration_s=duration + self.ts if keeper.t_start is not None else 0.0,
            peak_lean_deg=self.peak_theta_urad * 1e-6 / _RAD_PER_DEG,
            peak_steer_deg=self.peak_steer_deg / self.gear,
            log_path=self.log.path if self.log else None,
            calibration=self.calibration, loop=keeper.stats(),
            balancing_s=balance_s, gains_path=self.gains.path,
            balancing_mps=self.balance_deg * self.speed.m_per_deg / balance_s if balance_s > 0 else None)


