# ev3bike gains file: everything the brick needs to balance the bike, designed
# offline from a bike model (LQR via lqrd + Kalman predictor, docs/design.md).
# Every key, its unit and its range: docs/gains.md. Hand-editable; the brick's
# loader checks every key, shape and range before any motor moves.
# Regenerate with:  ev3bike design lego --prediction --out gains/delay.yaml
# (this overwrites the file, hand edits included)
format: ev3bike-gains/1           # schema of this file (docs/gains.md); the loader refuses others
provenance:                       # where these numbers came from (the brick does not use them)
  tool: "ev3bike 0.1.0"           # the design tool and its version
  params: "lego"                  # bike parameters: built-in name or file path
  params_sha256: "922e86c75282d4b896a9ac2d8f701be184612a7efd6da76495e0a69e7f5e0e6e" # SHA-256 of the parameters file's bytes
  date: "2026-12-21T12:39:02Z"    # UTC, when this file was written
  design_speed_mps: 0.531         # m/s, the parameters' design speed (thesis: 0.9 * 0.59)
  Q:                              # LQR state weight, x = [theta, delta, theta_dot, delta_dot]
    - [10.0, 0.0, 0.0, 0.0]
    - [0.0, 50.0, 0.0, 0.0]
    - [0.0, 0.0, 10.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0]
  R: 1.0                          # LQR input weight (u = steer duty fraction)
  Qn:                             # torque-noise covariance [T_theta, T_delta], (N m)^2
    - [2.0e-06, 0.0]
    - [0.0, 2.0e-06]
  Rn:                             # sensor-noise covariance [steer rad^2, gyro (rad/s)^2]
    - [2.5484784982225714e-05, 0.0]
    - [0.0, 7.538478498222571e-05]
  latency_s: 0.002                # s, sensor read -> duty write the design assumes (docs/design.md)
  duty_change_weight: 0.12        # per-tick weight on (u[k] - u[k-1])^2
  forced: false                   # true: written with --force despite a failed stability check
  model_sha256: "dbbcf51f522662aace2e4afe7e9b98dc81679773023dd952935fa22588f47b5e" # of output_matrix and each Ad, Bd: the brick refuses a hand edit of them
sample_time_s: 0.01               # s, the control period the gains are designed for
controller: {kind: lqr_delay}     # the law: u = -K x - K_u u_prev (latency-augmented; docs/gains.md)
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
  # K_u:      gain on the previous tick's duty u_prev, u = -K x - K_u u_prev
  # Bd_prev:  4 the previous duty's share of the sample (it drives the motor until the write):
  #           x[k+1|k] = Ad x + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])
  #           closed_loop_max_abs_eig is then that of the loop over [x; u_prev]
  # margins (comments only): the loop broken at the duty, latency included (docs/design.md):
  #   actuator gains it stays stable for, phase margin, delay margin, max |eig| of the whole loop
  - speed_mps: 0.25
    # actuator gain 0.52..1.98  phase margin  26.0 deg at  5.59 Hz  delay margin   12.9 ms  max |eig| 0.96341
    K: [-49.117324382701355, -3.6197270266435497, -5.347461748423829, -0.21894765734817756]
    Ad:
      - [1.0042059370361427, -2.2978406644296638e-05, 0.010011578041050939, 2.547998097175893e-05]
      - [0.0006959361939274546, 1.003366666628945, 3.335625519083369e-05, 0.009057752367907401]
      - [0.8418292731097954, -0.00400928158741163, 1.0037235893867231, 0.004925585814453261]
      - [0.13569813203197212, 0.6516193323938531, 0.0066967231380998995, 0.8187909510513409]
    Bd: [-0.0005369012581698137, 0.006889977853211088, -0.1330612190105555, 1.6774724004830388]
    K_u: -0.19895640905107181
    Bd_prev: [-0.00029843168134029423, 0.003736554060861713, -0.03224877956879965, 0.3791149642746076]
    L:
      - [0.009306958614663617, 0.01864370596892684]
      - [0.22570245747603354, -0.03434199172307015]
      - [-0.03473273456050095, 0.3493547336956912]
      - [2.0639693352649964, -1.4967800798639421]
    closed_loop_max_abs_eig: 0.9312849499210308
  - speed_mps: 0.3
    # actuator gain 0.416..2.15  phase margin  29.9 deg at  5.18 Hz  delay margin   16.0 ms  max |eig| 0.96325
    K: [-38.96949051038567, -2.60616023883547, -4.252977428929628, -0.13691097599120616]
    Ad:
      - [1.0042053612071786, -7.215410923459706e-05, 0.010011065737504833, 1.672084195391842e-05]
      - [0.0006972900137477866, 1.003352771886398, 3.953760242781907e-05, 0.009049673860314899]
      - [0.8416577015352977, -0.014056540337847494, 1.0036196092075542, 0.0032129546323064486]
      - [0.13609913613907235, 0.6487221606055283, 0.007891440241618886, 0.817276272023846]
    Bd: [-0.0005403446160950559, 0.00688649828777707, -0.13434039788391425, 1.676199753094602]
    K_u: -0.19944343292376873
    Bd_prev: [-0.00030166701450887276, 0.003733361658248021, -0.03295018312877049, 0.37844721744097687]
    L:
      - [0.00992414757166622, 0.018432373235063887]
      - [0.2181140745164701, -0.03833867456307354]
      - [-0.05101778600795571, 0.3574633819483113]
      - [1.9512405210226873, -1.5421141072788664]
    closed_loop_max_abs_eig: 0.9326505352064206
  - speed_mps: 0.35
    # actuator gain 0.384..2.28  phase margin  32.8 deg at  4.81 Hz  delay margin   18.9 ms  max |eig| 0.96309
    K: [-31.94668394230348, -1.862646417718567, -3.4974903762842295, -0.08036145559689413]
    Ad:
      - [1.0042047831259222, -0.0001298678775104045, 0.01001054559818354, 7.945546285455571e-06]
      - [0.0006986419955938381, 1.0033366881633103, 4.5711149564863387e-05, 0.009041590724348725]
      - [0.8414852343287021, -0.02581133112900098, 1.0035133007268366, 0.0014955237472426238]
      - [0.13649941675444613, 0.6453959972687762, 0.009083887055965387, 0.8157601945917916]
    Bd: [-0.0005437916329725536, 0.006883017796339291, -0.13562139760254777, 1.67492663943894]
    K_u: -0.199897277982782
    Bd_prev: [-0.000304907579748709, 0.0037301679055007178, -0.033653301359218006, 0.3777790190013787]
    L:
      - [0.010510019369893176, 0.018214357735796244]
      - [0.21008701237629926, -0.04208515246501689]
      - [-0.06650822760767956, 0.3663095380376779]
      - [1.8387244565299767, -1.582150712121415]
    closed_loop_max_abs_eig: 0.9339107319980859
  - speed_mps: 0.4
    # actuator gain 0.412..2.4  phase margin  34.7 deg at  4.50 Hz  delay margin   21.4 ms  max |eig| 0.96295
    K: [-26.820108729508195, -1.286915761782664, -2.94782927577438, -0.039275443085104604]
    Ad:
      - [1.0042042027910638, -0.00019611466771500796, 0.010010017607616009, -8.458620485081184e-07]
      - [0.0006999921388007395, 1.0033184086100078, 5.18768926167414e-05, 0.009033502960029404]
      - [0.8413118708350378, -0.03927214009137733, 1.0034046578014966, -0.00022668950105498778]
      - [0.13689897354344321, 0.6416388147154147, 0.01027406197389157, 0.8142427187520824]
    Bd: [-0.0005472423019516537, 0.006879536378950623, -0.13690421391788676, 1.6736530595477892]
    K_u: -0.20031356586012727
    Bd_prev: [-0.0003081533632040093, 0.003726972802720351, -0.03435812825460285, 0.37711036899684347]
    L:
      - [0.011062419445991845, 0.017991909417173966]
      - [0.20169636979075253, -0.045559706425343925]
      - [-0.08108980669275823, 0.3758286919639855]
      - [1.7275007462157388, -1.616975886638393]
    closed_loop_max_abs_eig: 0.9350611801188202
  - speed_mps: 0.45
    # actuator gain 0.442..2.49  phase margin  35.8 deg at  4.25 Hz  delay margin   23.4 ms  max |eig| 0.96283
    K: [-22.92862035838611, -0.8235106576971001, -2.532335103468259, -0.008257560847952296]
    Ad:
      - [1.0042036202013007, -0.0002708894046909755, 0.010009481750379566, -9.653339042924622e-06]
      - [0.0007013404427049596, 1.0032979264003963, 5.8034827598691225e-05, 0.009025410567428992]
      - [0.8411376104036968, -0.054437440863897076, 1.0032936743124232, -0.0019536677628697236]
      - [0.1372978061722088, 0.6374485945744751, 0.011461963388382236, 0.8127238445270274]
    Bd: [-0.0005506966161801148, 0.006876054035669151, -0.138188842580163, 1.6723790134567746]
    K_u: -0.20068734455040185
    Bd_prev: [-0.00031140435101445187, 0.0037237763500219383, -0.035064657806885675, 0.3764412674762113]
    L:
      - [0.011579802363770928, 0.017767324552112617]
      - [0.19302335989666902, -0.048746152756671275]
      - [-0.09467035918882771, 0.3859514130883016]
      - [1.6185822250824502, -1.646745069200293]
    closed_loop_max_abs_eig: 0.936095382261809
  - speed_mps: 0.5
    # actuator gain 0.463..2.56  phase margin  36.4 deg at  4.07 Hz  delay margin   24.8 ms  max |eig| 0.96276
    K: [-19.88520534960435, -0.43962356408676345, -2.2090523238802504, 0.015852785435458563]
    Ad:
      - [1.0042030353553366, -0.00035418698186834177, 0.010008938011099935, -1.847684067290213e-05]
      - [0.0007026869066443099, 1.0032752347319744, 6.41849505264719e-05, 0.009017313546671039]
      - [0.8409624523884267, -0.07130569458799513, 1.003180344164478, -0.003685393678500651]
      - [0.13769591430768716, 0.6328233277788828, 0.012647589692688891, 0.8112035719643061]
    Bd: [-0.0005541545688041147, 0.006872570766558195, -0.1394752793384146, 1.6711045012054078]
    K_u: -0.2010131553570805
    Bd_prev: [-0.00031466052931520785, 0.0037205785475349523, -0.035772884005540934, 0.37577171449612246]
    L:
      - [0.012061238964782625, 0.01754288463521161]
      - [0.1841530535066275, -0.051634010191273214]
      - [-0.10718133669541295, 0.39660515755051734]
      - [1.512888164498227, -1.6716752114661713]
    closed_loop_max_abs_eig: 0.9370051160774715
  - speed_mps: 0.531
    # actuator gain 0.473..2.59  phase margin  36.6 deg at  3.98 Hz  delay margin   25.6 ms  max |eig| 0.96276
    K: [-18.314386341622964, -0.23212154631625406, -2.0430178462748283, 0.028229926876913114]
    Ad:
      - [1.0042026716172099, -0.0004101093979145593, 0.010008596927660714, -2.3955439938831594e-05]
      - [0.0007035207899664583, 1.003260053333213, 6.799410178087969e-05, 0.009012291069615003]
      - [0.8408534033706021, -0.08261855498167256, 1.0031088983169316, -0.0047614404002369]
      - [0.13794237736539947, 0.6297363044783005, 0.013381534736442333, 0.8102603007612125]
    Bd: [-0.0005563003236266035, 0.006870410674787678, -0.14027377628943663, 1.6703140695227012]
    K_u: -0.20118850596303348
    Bd_prev: [-0.0003166819604431834, 0.0037185952321917223, -0.03621283366738949, 0.37535636495346225]
    L:
      - [0.012341509759693874, 0.017404777366630587]
      - [0.17859235042593893, -0.05327218925799726]
      - [-0.11438056557113518, 0.4034447822444564]
      - [1.4493348140425142, -1.6848177614170625]
    closed_loop_max_abs_eig: 0.9375024484868454
  - speed_mps: 0.6
    # actuator gain 0.487..2.64  phase margin  36.8 deg at  3.83 Hz  delay margin   26.7 ms  max |eig| 0.96288
    K: [-15.46017944456259, 0.16568258266167793, -1.743412039756126, 0.05056819988746434]
    Ad:
      - [1.0042018588896624, -0.0005463300734154693, 0.01000782682515607, -3.6171741641251114e-05]
      - [0.0007053743119864095, 1.0032231959267424, 7.646174428551035e-05, 0.009001105621433856]
      - [0.8406094410428898, -0.11014484293479507, 1.002946619631351, -0.007163018982781914]
      - [0.13848995577058, 0.6222596645147683, 0.015012010545293728, 0.8081588321432364]
    Bd: [-0.0005610813618155623, 0.006865601451127209, -0.1420535601330582, 1.6685540783990662]
    K_u: -0.20149707486665414
    Bd_prev: [-0.00032118840190594096, 0.0037141788937853615, -0.03719440228752112, 0.3744312544230742]
    L:
      - [0.012915532468845485, 0.01710313528716337]
      - [0.16616579222601213, -0.05650015013281613]
      - [-0.1288413515859928, 0.41921095633164956]
      - [1.314252502618977, -1.7081340377500533]
    closed_loop_max_abs_eig: 0.9384111195046907
  - speed_mps: 0.65
    # actuator gain 0.493..2.67  phase margin  36.9 deg at  3.76 Hz  delay margin   27.2 ms  max |eig| 0.96311
    K: [-13.812403983354221, 0.4105993829906618, -1.5721578504970444, 0.0633558176133211]
    Ad:
      - [1.0042012672673972, -0.0006551652174795349, 0.01000725934798542, -4.504305283136678e-05]
      - [0.0007067152520715557, 1.0031938353030152, 8.258840715140598e-05, 0.008992994717458673]
      - [0.8404315864419164, -0.1321125973017564, 1.0028262131758545, -0.00890888360255349]
      - [0.13888588843591523, 0.6163172964912109, 0.01619080188173431, 0.8066343651068006]
    Bd: [-0.0005645501884875071, 0.006862115404959899, -0.1433453956616034, 1.6672781679425077]
    K_u: -0.20164268071761518
    Bd_prev: [-0.000324460068443922, 0.003710977042853845, -0.03790768233749152, 0.37376034748230325]
    L:
      - [0.013289386807585978, 0.016891795414369172]
      - [0.15721677198497463, -0.058484723128883975]
      - [-0.1379725592765163, 0.4310185410342793]
      - [1.2225056756873172, -1.7203108109568122]
    closed_loop_max_abs_eig: 0.9388842272578508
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
