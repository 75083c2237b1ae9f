# ev3bike gains file: everything the brick needs to balance the bike, designed
# offline from a bike model (LQR via lqrd + Kalman predictor, docs/design.md).
# Every key, its unit and its range: docs/gains.md. Hand-editable; the brick's
# loader checks every key, shape and range before any motor moves.
# Regenerate with:  ev3bike design lego --thesis --out gains/thesis.yaml
# (this overwrites the file, hand edits included)
format: ev3bike-gains/1           # schema of this file (docs/gains.md); the loader refuses others
provenance:                       # where these numbers came from (the brick does not use them)
  tool: "ev3bike 0.1.0"           # the design tool and its version
  params: "lego"                  # bike parameters: built-in name or file path
  params_sha256: "062af95dc025627b60305c58c36788b545a06f02e32a37f477a0a23377864a93" # SHA-256 of the parameters file's bytes
  date: "2026-12-15T20:30:03Z"    # UTC, when this file was written
  design_speed_mps: 0.531         # m/s, the parameters' design speed (thesis: 0.9 * 0.59)
  Q:                              # LQR state weight, x = [theta, delta, theta_dot, delta_dot]
    - [10.0, 0.0, 0.0, 0.0]
    - [0.0, 5.0, 0.0, 0.0]
    - [0.0, 0.0, 10.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0]
  R: 1.0                          # LQR input weight (u = steer duty fraction)
  Qn:                             # torque-noise covariance [T_theta, T_delta], (N m)^2
    - [9.999999999999999e-06, 0.0]
    - [0.0, 9.999999999999999e-06]
  Rn:                             # sensor-noise covariance [steer rad^2, gyro (rad/s)^2]
    - [1.0e-07, 0.0]
    - [0.0, 5.0e-05]
  forced: false                   # true: written with --force despite a failed stability check
  model_sha256: "94d683db936b695fa932c445e156665a659f892a5f70aeb10d275daf37908420" # of output_matrix and each Ad, Bd: the brick refuses a hand edit of them
sample_time_s: 0.01               # s, the control period the gains are designed for
controller: {kind: lqr}           # the law: u = -K x (thesis 3.1; docs/gains.md)
output_matrix:                    # y = C x, y = [steer rad, gyro rad/s] (gyro gain 0.985)
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 0.985, 0.0]
schedule:                         # sorted by speed; the brick interpolates between entries
  # speed_mps: forward speed (m/s) this entry was designed at
  # K:   1x4 lqrd gain, u = -K x, u in duty fraction [-1, 1] per SI state unit
  # Ad:  4x4 zero-order-hold plant, rows of x[k+1] = Ad x[k] + Bd u[k]
  # Bd:  4 zero-order-hold input column for u
  # L:   4x2 Kalman predictor gain, columns for y = [steer rad, gyro rad/s]:
  #      x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1])
  # closed_loop_max_abs_eig: max |eig(Ad - Bd K)|, < 1 when the loop is stable
  # margins (comments only): the loop broken at the duty, latency included (docs/design.md):
  #   actuator gains it stays stable for, phase margin, delay margin, max |eig| of the whole loop
  - speed_mps: 0.25
    # actuator gain 0.351..1.97  phase margin  53.3 deg at  7.96 Hz  delay margin   18.1 ms  max |eig| 0.98437
    K: [-85.90519207472927, -5.5059517832335665, -9.405462295737895, -0.26959997328803265]
    Ad:
      - [1.0042059370361425, -2.297840664429664e-05, 0.010011578041050939, 2.547998097175892e-05]
      - [0.0006959361939274526, 1.0033666666289447, 3.335625519083369e-05, 0.009057752367907401]
      - [0.8418292731097952, -0.00400928158741163, 1.0037235893867233, 0.00492558581445326]
      - [0.1356981320319726, 0.6516193323938528, 0.006696723138099898, 0.8187909510513409]
    Bd: [-0.000835332939510108, 0.010626531914072802, -0.16530999857935522, 2.0565873647576463]
    L:
      - [0.05443666630940782, 0.019346388915388965]
      - [1.46660413415478, -0.02943469147733999]
      - [-2.267567187915496, 0.5708980780268671]
      - [57.9669725333545, -2.1847017905766526]
    closed_loop_max_abs_eig: 0.9779899468240053
  - speed_mps: 0.3
    # actuator gain 0.358..2.03  phase margin  53.7 deg at  7.64 Hz  delay margin   16.5 ms  max |eig| 0.98437
    K: [-68.032516856566, -3.725756453933088, -7.4920690994693855, -0.1259068166293881]
    Ad:
      - [1.0042053612071784, -7.215410923459708e-05, 0.010011065737504835, 1.6720841953918422e-05]
      - [0.0006972900137477966, 1.003352771886398, 3.953760242781908e-05, 0.009049673860314899]
      - [0.8416577015352982, -0.014056540337847492, 1.0036196092075542, 0.0032129546323064473]
      - [0.13609913613907373, 0.6487221606055283, 0.00789144024161889, 0.817276272023846]
    Bd: [-0.0008420116306039288, 0.010619859946025089, -0.16729058101268468, 2.054646970535578]
    L:
      - [0.054734983175845506, 0.01935825147249192]
      - [1.4593934900840122, -0.029613732952375564]
      - [-2.4597630347855195, 0.5765614553533451]
      - [57.453715082517824, -2.1871288623910137]
    closed_loop_max_abs_eig: 0.9778611429581583
  - speed_mps: 0.35
    # actuator gain 0.362..2.06  phase margin  53.9 deg at  7.42 Hz  delay margin   14.9 ms  max |eig| 0.98437
    K: [-55.65016328150911, -2.4220761486274807, -6.175092029313029, -0.027065527929424786]
    Ad:
      - [1.0042047831259222, -0.00012986787751040446, 0.01001054559818354, 7.945546285455566e-06]
      - [0.0006986419955938413, 1.0033366881633103, 4.571114956486341e-05, 0.009041590724348727]
      - [0.8414852343287018, -0.025811331129000987, 1.0035133007268366, 0.0014955237472426223]
      - [0.13649941675444688, 0.6453959972687762, 0.009083887055965387, 0.8157601945917916]
    Bd: [-0.0008486992127212629, 0.01061318570184001, -0.16927469896176583, 2.0527056584403187]
    L:
      - [0.055033776523937226, 0.019370311907597706]
      - [1.4521231118827416, -0.02978982967141556]
      - [-2.651844900903797, 0.5822913243471465]
      - [56.939721670722, -2.189292467666257]
    closed_loop_max_abs_eig: 0.9777365852413483
  - speed_mps: 0.4
    # actuator gain 0.366..2.08  phase margin  54.0 deg at  7.28 Hz  delay margin   12.7 ms  max |eig| 0.98437
    K: [-46.602370836975176, -1.4156797650236215, -5.220841218333919, 0.044513867417961345]
    Ad:
      - [1.0042042027910638, -0.000196114667715008, 0.010010017607616009, -8.458620485081187e-07]
      - [0.0006999921388007383, 1.0033184086100078, 5.187689261674143e-05, 0.0090335029600294]
      - [0.8413118708350381, -0.03927214009137735, 1.0034046578014966, -0.00022668950105498784]
      - [0.13689897354344302, 0.6416388147154151, 0.010274061973891583, 0.8142427187520824]
    Bd: [-0.0008553956651556633, 0.010606509181670972, -0.17126234217248967, 2.0507634285446326]
    L:
      - [0.05533314895468019, 0.019382567893231277]
      - [1.4447940405448276, -0.029962981324444547]
      - [-2.8437715370977688, 0.5880867281126235]
      - [56.425097773966115, -2.191194557835263]
    closed_loop_max_abs_eig: 0.9776335566181475
  - speed_mps: 0.45
    # actuator gain 0.368..2.1  phase margin  54.1 deg at  7.17 Hz  delay margin   21.0 ms  max |eig| 0.98437
    K: [-39.729652043040254, -0.6093842565010642, -4.503559317881701, 0.09830037895080072]
    Ad:
      - [1.0042036202013007, -0.00027088940469097546, 0.010009481750379565, -9.653339042924617e-06]
      - [0.0007013404427049586, 1.003297926400396, 5.8034827598691164e-05, 0.009025410567428989]
      - [0.8411376104036968, -0.05443744086389706, 1.0032936743124232, -0.0019536677628697215]
      - [0.13729780617220894, 0.6374485945744753, 0.011461963388382231, 0.8127238445270274]
    Bd: [-0.0008621009671945667, 0.010599830385691093, -0.17325350038704873, 2.048820280932987]
    L:
      - [0.05563320164884883, 0.019395017056093818]
      - [1.4374073323327847, -0.030133187689810614]
      - [-3.0355019569838464, 0.5939467120620134]
      - [55.90994876828676, -2.192837094335246]
    closed_loop_max_abs_eig: 0.9775734612285174
  - speed_mps: 0.5
    # actuator gain 0.369..2.11  phase margin  54.1 deg at  7.09 Hz  delay margin   21.2 ms  max |eig| 0.98437
    K: [-34.353614221057356, 0.05436971093119474, -3.9495875810828505, 0.13984327489402087]
    Ad:
      - [1.0042030353553368, -0.0003541869818683417, 0.010008938011099934, -1.847684067290213e-05]
      - [0.0007026869066443124, 1.0032752347319744, 6.41849505264719e-05, 0.00901731354667104]
      - [0.8409624523884269, -0.07130569458799513, 1.003180344164478, -0.00368539367850065]
      - [0.1376959143076876, 0.6328233277788831, 0.012647589692688895, 0.811203571964306]
    Bd: [-0.0008688150981193224, 0.010593149314093149, -0.17524816334395554, 2.04687621570153]
    L:
      - [0.055934034298594906, 0.019407656976871943]
      - [1.4299640588858142, -0.030300448623885135]
      - [-3.226995443652819, 0.5998703237521055]
      - [55.3943799080715, -2.1942220484012704]
    closed_loop_max_abs_eig: 0.9775808354341486
  - speed_mps: 0.531
    # actuator gain 0.369..2.11  phase margin  54.1 deg at  7.05 Hz  delay margin   21.3 ms  max |eig| 0.98437
    K: [-31.579735246671966, 0.4109037524906537, -3.6672144398379523, 0.16102873380490512]
    Ad:
      - [1.00420267161721, -0.00041010939791455935, 0.010008596927660714, -2.3955439938831594e-05]
      - [0.0007035207899664519, 1.0032600533332128, 6.79941017808797e-05, 0.009012291069615]
      - [0.8408534033706023, -0.08261855498167255, 1.0031088983169318, -0.0047614404002369]
      - [0.1379423773653984, 0.6297363044783008, 0.013381534736442333, 0.8102603007612125]
    Bd: [-0.0008729822840697868, 0.010589005906979402, -0.17648660995682608, 2.0456704344761634]
    L:
      - [0.056120985342886114, 0.019415588446980027]
      - [1.4253212984374237, -0.03040267117195422]
      - [-3.3455846690954814, 0.6035744999098642]
      - [55.0745624705015, -2.194952230420984]
    closed_loop_max_abs_eig: 0.9776304227877953
  - speed_mps: 0.6
    # actuator gain 0.368..2.12  phase margin  54.1 deg at  6.99 Hz  delay margin   21.5 ms  max |eig| 0.98437
    K: [-26.545869403099193, 1.0884326944129616, -3.1632976111271534, 0.19888858064041243]
    Ad:
      - [1.0042018588896624, -0.0005463300734154694, 0.010007826825156071, -3.6171741641251114e-05]
      - [0.0007053743119864064, 1.0032231959267426, 7.646174428551038e-05, 0.009001105621433856]
      - [0.8406094410428901, -0.1101448429347951, 1.002946619631351, -0.007163018982781912]
      - [0.13848995577057902, 0.6222596645147683, 0.01501201054529373, 0.8081588321432362]
    Bd: [-0.0008822697637215037, 0.01057978034491257, -0.17924796242057933, 2.0429853328221395]
    L:
      - [0.05653843037784499, 0.019433499183808618]
      - [1.414912180355043, -0.030626133958779753]
      - [-3.6091101393136515, 0.6119046302722267]
      - [54.36240289643909, -2.196227142393624]
    closed_loop_max_abs_eig: 0.9778952836926548
  - speed_mps: 0.65
    # actuator gain 0.366..2.13  phase margin  54.1 deg at  6.96 Hz  delay margin   21.6 ms  max |eig| 0.98437
    K: [-23.64815690648769, 1.5006787996957498, -2.8799955766015124, 0.22024115632708907]
    Ad:
      - [1.0042012672673972, -0.000655165217479535, 0.010007259347985416, -4.504305283136678e-05]
      - [0.0007067152520715573, 1.0031938353030152, 8.258840715140598e-05, 0.008992994717458673]
      - [0.8404315864419165, -0.13211259730175642, 1.0028262131758545, -0.008908883602553493]
      - [0.13888588843591532, 0.6163172964912105, 0.016190801881734312, 0.8066343651068006]
    Bd: [-0.0008890102569314293, 0.010573092447813738, -0.18125307799909496, 2.04103851542481]
    L:
      - [0.05684218512756828, 0.01944669639956686]
      - [1.407305796370105, -0.03078455838329505]
      - [-3.7996513262565688, 0.6180134293688433]
      - [53.84620443727435, -2.1968512728435106]
    closed_loop_max_abs_eig: 0.9782374931394147
machine:                          # the state machine: calibrate -> run -> stop (thesis 3.2)
  calibrate_s: 3.0                # s: kickstand down, bike still; gyro offset = mean reading (thesis 3.2)
  kick_down_pct: 20               # %: duty pressing the kickstand down (sign from hardware.kickstand.sign)
  kick_stall_ticks: 20            # ticks: kickstand position unchanged this long = on the ground
  kick_up_deg: 30                 # deg: kickstand motor travel to lift it (thesis 3.2)
  kick_up_speed_mps: 0.3          # m/s: kickstand up above this speed ...
  kick_down_speed_mps: 0.22       # m/s: ... and down again below this one (hysteresis)
  drive_pct: 90                   # %: drive duty while riding (thesis: 90 % -> 0.525 m/s)
  steer_cutoff_deg: 200           # deg: steer motor cut if |delta| exceeds it (thesis 3.2)
  obstacle_cm: 40                 # cm: ultrasonic distance below which the bike stops (thesis 3.2)
  time_limit_s: 10.0              # s: ride length; null = run until an obstacle is seen
  stop_ramp_s: 1.0                # s: drive duty ramped to 0 over this time when stopping
  fall_lean_deg: 45               # deg: estimated |lean| beyond this = fallen: stop
  overrun_limit: 10               # ticks: this many overruns in a row: stop
  slow_read_every: 10             # ticks: ultrasonic / battery / drive speed read every N ticks, staggered
hardware:                         # ports, signs and gearing: configuration, not code
  steer:     {port: outA, sign: 1, gear: 1.0}    # fork angle = sign * motor_deg / gear
  drive:     {port: outB, sign: 1, wheel_radius_m: 0.041}   # speed = sign * deg/s * pi/180 * radius
  kickstand: {port: outD, sign: 1}               # sign: +duty lifts the kickstand
  gyros:     [{port: in2, sign: 1}]              # two entries: their mean is used (thesis 3.3)
  ultrasonic: {port: in4}                        # obstacle sensor (US-DIST-CM)
excitation: {kind: none}          # added to u for identification runs (the lab):
                                  # {kind: prbs, amplitude: 0.05, period_ticks: 5, seed: 1}
                                  # {kind: chirp, amplitude: 0.05, f0_hz: 0.5, f1_hz: 10, duration_s: 8}
