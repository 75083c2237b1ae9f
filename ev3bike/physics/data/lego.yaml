# ev3bike bike parameters: the LEGO Mindstorms EV3 bike of the thesis
# "Control of a LEGO Mindstorms EV3 bike model" (Universita di Firenze), Appendix A,
# in its corrected variant (docs/thesis-variants.md says what differs from the print).
# Units SI: m, kg, s, rad (angles in *_deg keys are degrees). Meijaard (2007) frame:
# origin at the rear contact point, x forward, y right, z DOWN (heights are negative).
# Copy this file to describe your own bike: `ev3bike model my-bike.yaml`.
format: ev3bike-params/1
name: lego
description: LEGO Mindstorms EV3 bike (thesis Appendix A, corrected)
gravity: 9.81
wheelbase: 0.221            # w ("pitch" in Appendix A)
trail: 0.0237               # t
steer_axis_tilt_deg: 30     # lambda = 90 - alfa, alfa = 60 deg ("30deg around y")

bodies:
  # Masses and centres of mass were measured (a scale, callipers); the blocks only
  # give the inertia, so their masses need not add up to the body's (thesis 2.5).
  rear_wheel:               # rw, Meijaard's R: hollow cylinder (wheel and tyre)
    mass: 0.0346
    radius: 0.041
    blocks:
      - {name: wheel, shape: hollow_cylinder, mass: 0.0346, length: 0.015,
         outer_radius: 0.041, inner_radius: 0.026, axis: y, draw_at: [0, 0, 0]}
  rear_frame:               # rf, Meijaard's B: the EV3 brick (F) and the motors (G)
    mass: 0.6824
    com: [0.0768, 0, -0.1005]
    tilt_deg: 30            # the blocks are built tilted by 30 deg about y (Appendix A: TF = R*diag*R')
    blocks:
      # axis_distances: Appendix A's per-axis Huygens-Steiner distances (IxxF = ... + m1*r1^2, IzzF = ... + m1*r1z^2)
      - {name: F (EV3 brick), shape: box, mass: 0.3924, size: [0.206, 0.087, 0.048],
         axis_distances: [0.02, 0.02, 0.015], draw_at: [0.0, 0, -0.02]}
      - {name: G (motors), shape: box, mass: 0.2930, size: [0.110, 0.087, 0.052],
         axis_distances: [0.017, 0.02, 0.02], draw_at: [0.0, 0, 0.03]}
  front_frame:              # ff, Meijaard's H: fork legs B and C, hub D, steer shaft E
    mass: 0.0160
    com: [0.207, 0, -0.09]
    tilt_deg: 30            # the steer axis tilt
    blocks:
      - name: fork legs and hub
        shape: group
        axis_distances: [0.023, 0.023, 0]     # Appendix A: + (mB*2+mD)*0.023^2 on Ixx and Iyy
        blocks:
          - {name: B (fork leg), shape: cylinder, mass: 0.0016, length: 0.07, diameter: 0.005, axis: z,
             axis_distances: [0.028, 0.028, 0.016], draw_at: [-0.012, -0.028, 0.014]}
          # Appendix A's IzzBC counts one fork leg only; kept as printed so the numbers match its script.
          - {name: C (fork leg), shape: cylinder, mass: 0.0016, length: 0.07, diameter: 0.005, axis: z,
             axis_distances: [0.028, 0.028, 0.016], counted_axes: [x, y], draw_at: [-0.012, 0.028, 0.014]}
          - {name: D (hub), shape: box, mass: 0.0084, size: [0.024, 0.04, 0.014], draw_at: [-0.012, 0, -0.028]}
      - {name: E (steer shaft), shape: cylinder, mass: 0.0016, length: 0.07, diameter: 0.005, axis: z,
         draw_at: [-0.012, 0, -0.063]}
  front_wheel:              # fw, Meijaard's F: wheel R and axle A
    mass: 0.0297
    radius: 0.041
    blocks:
      - {name: R (wheel), shape: hollow_cylinder, mass: 0.0297, length: 0.015,
         outer_radius: 0.041, inner_radius: 0.026, axis: y, draw_at: [0, 0, 0]}
      - {name: A (axle), shape: cylinder, mass: 0.0013, length: 0.047, diameter: 0.005, axis: y,
         draw_at: [0, 0, 0]}

steer_motor:                # EV3 medium motor on the steer (thesis 2.4)
  kt_over_ra: 0.007806      # kt/Ra, N m / V
  v_max: 10                 # V: duty 100 % applies v_max (k = v_max * kt/Ra)
  beta: 0.006689            # N m s / rad: T_delta = k u - beta delta_dot
  inertia: 0.0002873        # J, kg m^2, added to M22; J / beta = 0.043 s, the thesis's tau

sensors:                    # thesis 2.6, Appendix A "sensors parameters"
  gyro_gain: 0.985          # y2 = 0.985 theta_dot
  gyro_resolution_dps: 1    # GYRO-RATE is an integer in deg/s
  gyro_noise_power: 1.5e-6  # WN_power
  gyro_noise_band_s: 0.03   # WN_Ts; variance = power / band = 5e-5 (rad/s)^2
  gyro_offset_dps: 0        # the script's 0.0054 is commented out
  encoder_resolution_deg: 1
  encoder_variance: 1.0e-7  # varEnc, rad^2

drive:                      # EV3 large motor on the rear wheel
  # duty (%) -> forward speed (m/s), Appendix A's comment
  duty_speed: [[60, 0.355], [70, 0.42], [80, 0.46], [90, 0.525], [100, 0.59]]
  wheel_radius: 0.041
  lag_s: 0.3                # first-order lag of the speed (not in the thesis: an assumption of the simulator)

design:                     # thesis 3.1, Appendix A
  sample_time_s: 0.01
  Q: [10, 5, 10, 1]         # diag(theta, delta, theta_dot, delta_dot)
  R: 1                      # "a unit matrix" (3.1.1)
  torque_noise_power: [1.0e-7, 1.0e-7]   # pr_theta, pr_delta; Qn = power / Ts
  # Rn defaults to diag(encoder_variance, gyro_noise_power / gyro_noise_band_s)
  design_speed: 0.531       # 0.9 * 0.59 m/s
  speeds: [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]
  # Beyond the thesis (docs/design.md, "latency and chatter"); `ev3bike design --thesis` ignores these.
  latency_s: 0.002          # sensor read -> duty acting on the brick: its expected 1.3-3.5 ms (docs/runtime.md "Latency")
  duty_change_weight: 0.12  # per tick on (u[k] - u[k-1])^2; the thesis's R costs R * Ts = 0.01 per tick
  quantisation_noise: true  # Rn += (1 deg)^2/12, (1 deg/s)^2/12: the encoder's and gyro's steps
  new_design:               # weights of `ev3bike design --prediction` (lqr_delay, gains/delay.yaml) where they differ from the thesis's
    Q: [10, 50, 10, 1]      # a steer weight 10x the thesis's: the fork kept nearer straight
    torque_noise_power: [2.0e-8, 2.0e-8]   # a fifth of the thesis's: a smoother estimator
  current_design:           # `ev3bike design` (lqr_current; the default before session 10, now gains/default.yaml's 9-ms sheet; docs/design.md "Session 6"): tuned for it, over new_design
    Q: [1967.15, 76.4574, 0.330198, 1.00175]
    duty_change_weight: 1.15306
    torque_noise_power: [1.88755e-7, 9.97889e-9]
    Rn: [1.0e-7, 4.9425e-5]   # the encoder's as the thesis's; the gyro's 0.99x new_design's (quantisation added on top)
  tuned_design:             # `ev3bike design --tune` (docs/design.md "Tuning"): lqr_current's own numbers tuned, from the
                            # Riccati design of these weights (over current_design's) at every speed from below_mps up
    Q: [5390, 25.65, 0.1016, 1.003]          # session 7's centred search (docs/design.md "Session 7")
    duty_change_weight: 1.168
    torque_noise_power: [1.176e-7, 2.099e-8]
    Rn: [1.0e-7, 4.98945e-5]                 # the gyro's 0.9986x new_design's (gains/delay.yaml's) with its quantisation (added on top)
    latency_s: 0.00926                       # s, the latency the start is designed for (centred on 0-42 ms), not the brick's
    loops: [[1, 0.042], [1, 0.032], [0.4, 0.002], [1.5, 0.002], [1, 0.0], [1, 0.009]]   # [motor gain, true delay s]
    sign_share_max: 0.12                     # Gaussian sign-change share at the brick's latency and at 9 ms
    lean_cap: 1.2                            # lean RMS at the brick's latency, x the thesis design's
    transient: [0.042, 0.3]                  # [delay s, cap]: sqrt(sum u^2 Ts) from a 1-deg lean in that loop
    duty_rms: [0.042, 0.15]                  # [delay s, cap]: the duty's RMS fraction under the noise in that loop
    iterations: 300                          # SLSQP iterations per round
    polish: 0                                # sweeps after the first, each entry from its own last numbers (0: the drift check redoes the one)
    below_mps: 0.25                          # every scheduled speed is tuned
    sheets: [[0.002, tuned], [0.009, 0.002]] # [measured latency s, design]: the file's law, scheduled on the brick's
                                             # measured steer latency: up to 2 ms the search above (stands 0.04 s), from
                                             # 9 ms the Riccati lqr_current designed at 2 ms (the default before
                                             # session 10: every 0-9 ms goal met), blended between (docs/design.md "Tuning")
