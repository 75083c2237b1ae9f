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


def quantise(x, step=1.0):
    """Nearest multiple of ``step`` (halves away from zero, as Simulink's Quantizer)."""
    n = math.floor(abs(x) / step + 0.5)
    return math.copysign(n * step, x) if n else 0.0


def encoder_deg(angle_rad, resolution_deg=1.0):
    """A tacho encoder's reading of ``angle_rad``: int degrees."""
    return int(quantise(math.degrees(angle_rad), resolution_deg))


def gyro_dps(rate_rps, noise_rps=0.0, resolution_dps=1.0):
    """The gyro's GYRO-RATE value: rate (gain and offset already in) + noise, quantised, clamped."""
    value = quantise(math.degrees(rate_rps + noise_rps), resolution_dps)
    return int(max(-GYRO_RANGE_DPS, min(GYRO_RANGE_DPS, value)))


def ultrasonic_mm(distance_m, noise_mm=0.0):
    """US-DIST-CM ``value0`` for an obstacle ``distance_m`` ahead (None: nothing)."""
    if distance_m is None:
        return US_NOTHING_MM
    mm = quantise(distance_m * 1000.0 + noise_mm, 1.0)
    return int(max(0, min(US_NOTHING_MM, mm)))
