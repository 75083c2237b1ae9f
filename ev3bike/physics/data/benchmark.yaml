# ev3bike bike parameters: the benchmark bicycle of Meijaard, Papadopoulos, Ruina and
# Schwab (2007), "Linearized dynamics equations for the balance and steer of a bicycle:
# a benchmark and review", Proc. R. Soc. A 463, Table 1. Four bodies given directly.
# No steer motor: the input is the steer torque (N m).
format: ev3bike-params/1
name: benchmark
description: Meijaard et al. (2007) benchmark bicycle, Table 1
gravity: 9.81
wheelbase: 1.02
trail: 0.08
steer_axis_tilt_deg: 18       # lambda = pi/10

bodies:
  rear_wheel:                 # R
    mass: 2
    radius: 0.3
    inertia: {xx: 0.0603, yy: 0.12}
  rear_frame:                 # B, with the rider
    mass: 85
    com: [0.3, 0, -0.9]
    inertia: [[9.2, 0, 2.4], [0, 11, 0], [2.4, 0, 2.8]]
  front_frame:                # H
    mass: 4
    com: [0.9, 0, -0.7]
    inertia: [[0.05892, 0, -0.00756], [0, 0.06, 0], [-0.00756, 0, 0.00708]]
  front_wheel:                # F
    mass: 3
    radius: 0.35
    inertia: {xx: 0.1405, yy: 0.28}

sensors:
  gyro_gain: 1.0

design:
  sample_time_s: 0.01
  Q: [1, 1, 1, 1]
  R: 1
  Qn: [1.0e-3, 1.0e-3]
  Rn: [1.0e-7, 5.0e-5]
  design_speed: 5.0
  speeds: [2.0, 3.0, 4.0, 5.0, 6.0]
