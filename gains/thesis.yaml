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
  params_sha256: "922e86c75282d4b896a9ac2d8f701be184612a7efd6da76495e0a69e7f5e0e6e" # SHA-256 of the parameters file's bytes
  date: "2026-12-21T12:38:57Z"    # UTC, when this file was written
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
  model_sha256: "d92dc7944d1ddc29eee72179cfa597703a66c5e50bd6e6bb11a1fba40c59a88c" # of output_matrix and each Ad, Bd: the brick refuses a hand edit of them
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
    K: [-85.90519207473223, -5.505951783233824, -9.405462295738216, -0.26959997328805535]
    Ad:
      - [1.0042059370361425, -2.297840664429666e-05, 0.010011578041050939, 2.5479980971758934e-05]
      - [0.0006959361939274535, 1.0033666666289447, 3.335625519083369e-05, 0.009057752367907401]
      - [0.8418292731097952, -0.004009281587411637, 1.0037235893867233, 0.004925585814453263]
      - [0.13569813203197262, 0.6516193323938528, 0.0066967231380998995, 0.8187909510513409]
    Bd: [-0.000835332939510108, 0.0106265319140728, -0.16530999857935524, 2.0565873647576463]
    L:
      - [0.054436666309622316, 0.019346388915409463]
      - [1.4666041341547953, -0.029434691477338328]
      - [-2.267567187915154, 0.5708980780269014]
      - [57.96697253335555, -2.184701790576529]
    closed_loop_max_abs_eig: 0.9779899468240026
  - speed_mps: 0.3
    # actuator gain 0.358..2.03  phase margin  53.7 deg at  7.64 Hz  delay margin   16.5 ms  max |eig| 0.98437
    K: [-68.03251685657663, -3.7257564539338737, -7.492069099470467, -0.1259068166294633]
    Ad:
      - [1.0042053612071784, -7.215410923459709e-05, 0.010011065737504835, 1.6720841953918425e-05]
      - [0.0006972900137477976, 1.003352771886398, 3.953760242781908e-05, 0.009049673860314899]
      - [0.8416577015352982, -0.0140565403378475, 1.0036196092075542, 0.003212954632306449]
      - [0.13609913613907376, 0.6487221606055285, 0.00789144024161889, 0.817276272023846]
    Bd: [-0.000842011630603929, 0.01061985994602509, -0.16729058101268474, 2.054646970535579]
    L:
      - [0.05473498317584459, 0.019358251472492684]
      - [1.459393490084021, -0.029613732952375446]
      - [-2.459763034785601, 0.5765614553533388]
      - [57.45371508251883, -2.187128862390988]
    closed_loop_max_abs_eig: 0.9778611429581584
  - speed_mps: 0.35
    # actuator gain 0.362..2.06  phase margin  53.9 deg at  7.42 Hz  delay margin   14.9 ms  max |eig| 0.98437
    K: [-55.650163281510565, -2.422076148627602, -6.175092029313169, -0.027065527929434625]
    Ad:
      - [1.0042047831259222, -0.0001298678775104045, 0.01001054559818354, 7.945546285455566e-06]
      - [0.0006986419955938421, 1.0033366881633103, 4.5711149564863366e-05, 0.009041590724348727]
      - [0.8414852343287018, -0.025811331129000987, 1.0035133007268366, 0.0014955237472426223]
      - [0.13649941675444688, 0.6453959972687762, 0.009083887055965382, 0.8157601945917916]
    Bd: [-0.0008486992127212629, 0.01061318570184001, -0.16927469896176583, 2.0527056584403187]
    L:
      - [0.05503377652396161, 0.01937031190759575]
      - [1.452123111882741, -0.029789829671415222]
      - [-2.6518449009038076, 0.5822913243471445]
      - [56.93972167072201, -2.18929246766622]
    closed_loop_max_abs_eig: 0.9777365852413434
  - speed_mps: 0.4
    # actuator gain 0.366..2.08  phase margin  54.0 deg at  7.28 Hz  delay margin   12.7 ms  max |eig| 0.98437
    K: [-46.60237083697348, -1.4156797650234452, -5.220841218333754, 0.044513867417972704]
    Ad:
      - [1.0042042027910638, -0.000196114667715008, 0.010010017607616009, -8.45862048508119e-07]
      - [0.0006999921388007383, 1.0033184086100078, 5.1876892616741436e-05, 0.0090335029600294]
      - [0.8413118708350381, -0.03927214009137735, 1.0034046578014966, -0.00022668950105498784]
      - [0.13689897354344302, 0.6416388147154151, 0.010274061973891583, 0.8142427187520824]
    Bd: [-0.0008553956651556633, 0.010606509181670972, -0.17126234217248967, 2.0507634285446326]
    L:
      - [0.05533314895467638, 0.01938256789323147]
      - [1.4447940405448298, -0.029962981324444454]
      - [-2.843771537097808, 0.5880867281126196]
      - [56.425097773966385, -2.191194557835248]
    closed_loop_max_abs_eig: 0.9776335566181495
  - speed_mps: 0.45
    # actuator gain 0.368..2.1  phase margin  54.1 deg at  7.17 Hz  delay margin   21.0 ms  max |eig| 0.98437
    K: [-39.72965204303889, -0.6093842565009864, -4.50355931788158, 0.09830037895080874]
    Ad:
      - [1.0042036202013007, -0.0002708894046909754, 0.010009481750379565, -9.653339042924617e-06]
      - [0.0007013404427049454, 1.003297926400396, 5.803482759869114e-05, 0.009025410567428989]
      - [0.8411376104036968, -0.05443744086389706, 1.0032936743124232, -0.0019536677628697215]
      - [0.13729780617220613, 0.6374485945744753, 0.011461963388382224, 0.8127238445270274]
    Bd: [-0.0008621009671945666, 0.010599830385691093, -0.1732535003870487, 2.048820280932987]
    L:
      - [0.05563320164884146, 0.01939501705609477]
      - [1.4374073323327847, -0.03013318768981054]
      - [-3.0355019569837545, 0.5939467120620209]
      - [55.90994876828679, -2.1928370943352578]
    closed_loop_max_abs_eig: 0.9775734612285196
  - speed_mps: 0.5
    # actuator gain 0.369..2.11  phase margin  54.1 deg at  7.09 Hz  delay margin   21.2 ms  max |eig| 0.98437
    K: [-34.35361422105847, 0.054369710931149506, -3.949587581082956, 0.1398432748940141]
    Ad:
      - [1.0042030353553368, -0.0003541869818683417, 0.010008938011099934, -1.847684067290213e-05]
      - [0.0007026869066443121, 1.0032752347319744, 6.418495052647194e-05, 0.00901731354667104]
      - [0.8409624523884269, -0.07130569458799513, 1.003180344164478, -0.00368539367850065]
      - [0.1376959143076876, 0.632823327778883, 0.0126475896926889, 0.811203571964306]
    Bd: [-0.0008688150981193224, 0.01059314931409315, -0.17524816334395554, 2.04687621570153]
    L:
      - [0.055934034298587273, 0.019407656976873078]
      - [1.429964058885814, -0.03030044862388522]
      - [-3.226995443652841, 0.5998703237520989]
      - [55.39437990807123, -2.1942220484012767]
    closed_loop_max_abs_eig: 0.9775808354341464
  - speed_mps: 0.531
    # actuator gain 0.369..2.11  phase margin  54.1 deg at  7.05 Hz  delay margin   21.3 ms  max |eig| 0.98437
    K: [-31.579735246672087, 0.41090375249063726, -3.6672144398379634, 0.16102873380490437]
    Ad:
      - [1.00420267161721, -0.0004101093979145594, 0.010008596927660714, -2.395543993883158e-05]
      - [0.0007035207899664533, 1.0032600533332128, 6.799410178087969e-05, 0.009012291069615]
      - [0.8408534033706023, -0.08261855498167256, 1.0031088983169318, -0.0047614404002368944]
      - [0.13794237736539847, 0.629736304478301, 0.01338153473644233, 0.8102603007612124]
    Bd: [-0.0008729822840697871, 0.010589005906979405, -0.17648660995682616, 2.0456704344761643]
    L:
      - [0.056120985343009404, 0.019415588446983417]
      - [1.4253212984374082, -0.030402671171955338]
      - [-3.3455846690956177, 0.6035744999098517]
      - [55.0745624705008, -2.1949522304210403]
    closed_loop_max_abs_eig: 0.9776304227877946
  - speed_mps: 0.6
    # actuator gain 0.368..2.12  phase margin  54.1 deg at  6.99 Hz  delay margin   21.5 ms  max |eig| 0.98437
    K: [-26.545869403099058, 1.0884326944129732, -3.163297611127125, 0.19888858064041412]
    Ad:
      - [1.0042018588896624, -0.0005463300734154694, 0.010007826825156071, -3.6171741641251114e-05]
      - [0.0007053743119864045, 1.0032231959267426, 7.646174428551031e-05, 0.009001105621433856]
      - [0.8406094410428901, -0.1101448429347951, 1.002946619631351, -0.007163018982781912]
      - [0.13848995577057902, 0.6222596645147683, 0.015012010545293717, 0.8081588321432362]
    Bd: [-0.0008822697637215038, 0.01057978034491257, -0.17924796242057936, 2.0429853328221395]
    L:
      - [0.05653843037783081, 0.01943349918380764]
      - [1.4149121803550397, -0.03062613395878004]
      - [-3.609110139313708, 0.611904630272227]
      - [54.36240289643912, -2.1962271423936435]
    closed_loop_max_abs_eig: 0.9778952836926552
  - speed_mps: 0.65
    # actuator gain 0.366..2.13  phase margin  54.1 deg at  6.96 Hz  delay margin   21.6 ms  max |eig| 0.98437
    K: [-23.648156906487444, 1.5006787996957693, -2.879995576601495, 0.22024115632709]
    Ad:
      - [1.0042012672673972, -0.000655165217479535, 0.010007259347985416, -4.504305283136678e-05]
      - [0.0007067152520715562, 1.0031938353030152, 8.258840715140603e-05, 0.008992994717458673]
      - [0.8404315864419165, -0.13211259730175642, 1.0028262131758545, -0.008908883602553493]
      - [0.13888588843591532, 0.6163172964912105, 0.01619080188173432, 0.8066343651068006]
    Bd: [-0.0008890102569314294, 0.010573092447813738, -0.18125307799909496, 2.04103851542481]
    L:
      - [0.05684218512760044, 0.01944669639956644]
      - [1.4073057963701074, -0.030784558383295014]
      - [-3.7996513262564315, 0.6180134293688487]
      - [53.846204437274395, -2.1968512728435274]
    closed_loop_max_abs_eig: 0.9782374931394158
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
