"""What the simulated bike's sensors report, in the devices' own units.

* Encoders (thesis 2.6): 1 degree resolution, a quantiser on the angle.
* Gyro (thesis 2.6, appendix A): the lean rate through the sensor's gain,
  plus an offset and white noise, quantised to 1 deg/s; the EV3 gyro's
  GYRO-RATE range is -440..440 deg/s.
* Ultrasonic (thesis 1.2, ev3dev's ``lego-ev3-us``): distance in US-DIST-CM
  ``value0`` units (tenths of a centimetre, i.e. mm), 0..2550, where 2550 means
  nothing in range (255 cm).
"""
import math

GYRO_RANGE_DPS = 440

#: The simulated gyro's offset when neither the parameters nor the world give one,
#: deg/s: the thesis script's commented-out ``offset_gyro = 0.0054`` rad/s
#: (Appendix A), so a default ride exercises the calibration's
#: offset removal. lego.yaml's ``gyro_offset_dps: 0`` is the script as it ran.
DEFAULT_GYRO_OFFSET_DPS = math.degrees(0.0054)
US_NOTHING_MM = 2550
#: math.degrees' factor (CPython's ``radToDeg``, 180 / pi in doubles): ``x * DEG_PER_RAD`` is ``math.degrees(x)``
#: to the bit (tests/sim/test_parts.py)
DEG_PER_RAD = 180.0 / math.pi


def quantise(x, step=1.0):
    """Nearest multiple of ``step`` (halves away from zero, as Simulink's Quantizer)."""
    n = math.floor(abs(x) / step + 0.5)
    return math.copysign(n * step, x) if n else 0.0


def encoder_deg(angle_rad, resolution_deg=1.0):
    """A tacho encoder's reading of ``angle_rad``: int degrees."""
    if resolution_deg == 1.0:
        # quantise at a step of 1 (x / 1.0 is x, n * 1.0 is n) without its calls: the same int (int()
        # truncates a sum >= 0.5 as floor does, 0.5 - d is abs(d) + 0.5; NaN and inf raise as floor does)
        d = angle_rad * DEG_PER_RAD
        return int(d + 0.5) if d >= 0.0 else -int(0.5 - d)
    return int(quantise(math.degrees(angle_rad), resolution_deg))


def gyro_dps(rate_rps, noise_rps=0.0, resolution_dps=1.0):
    """The gyro's GYRO-RATE value: rate (gain and offset already in) + noise, quantised, clamped."""
    if resolution_dps == 1.0:
        d = (rate_rps + noise_rps) * DEG_PER_RAD
        value = int(d + 0.5) if d >= 0.0 else -int(0.5 - d)        # encoder_deg's quantise at 1
        return GYRO_RANGE_DPS if value > GYRO_RANGE_DPS else -GYRO_RANGE_DPS if value < -GYRO_RANGE_DPS else value
    value = quantise(math.degrees(rate_rps + noise_rps), resolution_dps)
    return int(max(-GYRO_RANGE_DPS, min(GYRO_RANGE_DPS, value)))


def ultrasonic_mm(distance_m, noise_mm=0.0):
    """US-DIST-CM ``value0`` for an obstacle ``distance_m`` ahead (None: nothing)."""
    if distance_m is None:
        return US_NOTHING_MM
    mm = quantise(distance_m * 1000.0 + noise_mm, 1.0)
    return int(max(0, min(US_NOTHING_MM, mm)))
