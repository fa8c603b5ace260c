format: gxprob-prototypes/1
tau: 0.5
alpha: 1.0
beta: 40.0
alpha0: 1.0
gripper:
  stroke: 0.11
  palm_height: 0.07
  palm_width: 0.2
  palm_depth: 0.06
  finger_length: 0.054
  finger_width: 0.02
  finger_thickness: 0.012
  pad_depth: 0.02
  max_force: 80.0
  mass: 0.73
  name: gxprob-hand
metadata:
  script: scripts/make_prototypes.py
  training_objects:
  - box 0.045x0.100x0.170 m
  - box 0.060x0.075x0.120 m
  - box 0.040x0.060x0.220 m
  - box 0.065x0.065x0.150 m
  - cylinder r x h 0.025x0.160 m
  - cylinder r x h 0.032x0.220 m
  - cylinder r x h 0.038x0.120 m
  - cylinder r x h 0.028x0.100 m
  - YcbChipsCan
  - YcbTennisBall
  - YcbStrawberry
  - YcbHammer
  - YcbMediumClamp
  - YcbScissors
  - YcbMasterChefCan
  - YcbPottedMeatCan
  objects:
  - name: box 0.045x0.100x0.170 m
    kind: box
    size:
    - 0.045
    - 0.1
    - 0.17
    yaw: 0.0
    candidates: 9
    trials: 27
    successes: 21
    robust: 7
    parts: 21
  - name: box 0.060x0.075x0.120 m
    kind: box
    size:
    - 0.06
    - 0.075
    - 0.12
    yaw: 0.3
    candidates: 8
    trials: 24
    successes: 24
    robust: 8
    parts: 24
  - name: box 0.040x0.060x0.220 m
    kind: box
    size:
    - 0.04
    - 0.06
    - 0.22
    yaw: 0.6
    candidates: 8
    trials: 24
    successes: 24
    robust: 8
    parts: 24
  - name: box 0.065x0.065x0.150 m
    kind: box
    size:
    - 0.065
    - 0.065
    - 0.15
    yaw: 0.8999999999999999
    candidates: 8
    trials: 24
    successes: 24
    robust: 8
    parts: 24
  - name: cylinder r x h 0.025x0.160 m
    kind: cylinder
    radius: 0.025
    height: 0.16
    candidates: 11
    trials: 33
    successes: 33
    robust: 11
    parts: 33
  - name: cylinder r x h 0.032x0.220 m
    kind: cylinder
    radius: 0.032
    height: 0.22
    candidates: 11
    trials: 33
    successes: 33
    robust: 11
    parts: 33
  - name: cylinder r x h 0.038x0.120 m
    kind: cylinder
    radius: 0.038
    height: 0.12
    candidates: 11
    trials: 33
    successes: 33
    robust: 11
    parts: 33
  - name: cylinder r x h 0.028x0.100 m
    kind: cylinder
    radius: 0.028
    height: 0.1
    candidates: 11
    trials: 33
    successes: 32
    robust: 11
    parts: 32
  - name: YcbChipsCan
    kind: ycb
    yaw: 0.0
    candidates: 11
    trials: 33
    successes: 33
    robust: 11
    parts: 33
  - name: YcbTennisBall
    kind: ycb
    yaw: 0.5
    candidates: 11
    trials: 33
    successes: 23
    robust: 8
    parts: 23
  - name: YcbStrawberry
    kind: ycb
    yaw: 1.0
    candidates: 11
    trials: 33
    successes: 5
    robust: 2
    parts: 5
  - name: YcbHammer
    kind: ycb
    yaw: 1.5
    candidates: 15
    trials: 45
    successes: 5
    robust: 1
    parts: 3
  - name: YcbMediumClamp
    kind: ycb
    yaw: 2.0
    candidates: 11
    trials: 33
    successes: 5
    robust: 2
    parts: 5
  - name: YcbScissors
    kind: ycb
    yaw: 2.5
    candidates: 15
    trials: 45
    successes: 9
    robust: 3
    parts: 9
  - name: YcbMasterChefCan
    kind: ycb
    yaw: 3.0
    candidates: 11
    trials: 33
    successes: 33
    robust: 11
    parts: 33
  - name: YcbPottedMeatCan
    kind: ycb
    yaw: 3.5
    candidates: 15
    trials: 45
    successes: 12
    robust: 4
    parts: 12
  excluded_evaluation_objects:
  - YcbCrackerBox
  - YcbMustardBottle
  - YcbTomatoSoupCan
  - YcbGelatinBox
  - YcbFoamBrick
  - YcbPowerDrill
  - YcbBanana
  - YcbPear
  settings:
    seed: 0
    seeds_per_grasp: 3
    min_success: 0.5
    min_count: 1
    teach: nominal
    noise:
      position: 0.003
      rotation: 0.08726646259971647
  trials: 531
  successes: 349
  parts_taught: 347
  run_time_s: 135.6
prototypes:
- count: 15
  grasp:
  - - -0.0
    - -0.0
    - -1.0
    - 0.0
  - - 1.0
    - 0.0
    - -0.0
    - 0.0
  - - 0.0
    - -1.0
    - 0.0
    - 0.068
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 24
  grasp:
  - - -0.999998777375343
    - 0.0015637288188823473
    - 0.0
    - -4.6383705361710344e-05
  - - 0.0015637288188823473
    - 0.999998777375343
    - 0.0
    - -0.029662207469581668
  - - 0.0
    - 0.0
    - -1.0
    - 0.1573658054977391
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 9
  grasp:
  - - 0.001563728818882286
    - 0.999998777375343
    - 0.0
    - 0.0
  - - 0.999998777375343
    - -0.001563728818882286
    - 0.0
    - 0.0
  - - 0.0
    - 0.0
    - -1.0
    - 0.15832548172528904
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 24
  grasp:
  - - -0.29552020666133955
    - -0.0
    - -0.955336489125606
    - 0.0
  - - 0.955336489125606
    - 0.0
    - -0.29552020666133955
    - 0.0
  - - 0.0
    - -1.0
    - 0.0
    - 0.048
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 30
  grasp:
  - - 0.9553364891256061
    - 0.0
    - -0.2955202066613392
    - 0.0
  - - 0.2955202066613392
    - 0.0
    - 0.9553364891256061
    - 0.0
  - - 0.0
    - -1.0
    - 0.0
    - 0.048
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 45
  grasp:
  - - -0.9961982174278204
    - -0.08711550719379946
    - 0.0
    - 0.0
  - - -0.08711550719379946
    - 0.9961982174278204
    - 0.0
    - 0.0
  - - 0.0
    - 0.0
    - -1.0
    - 0.13724644487605375
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 59
  grasp:
  - - 0.479425538604203
    - 0.0
    - -0.8775825618903728
    - 0.0
  - - 0.8775825618903728
    - 0.0
    - 0.479425538604203
    - 0.0
  - - 0.0
    - -1.0
    - 0.0
    - 0.064
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 96
  grasp:
  - - 0.479425538604203
    - 0.0
    - -0.8775825618903728
    - 0.0
  - - 0.8775825618903728
    - 0.0
    - 0.479425538604203
    - 0.0
  - - 0.0
    - -1.0
    - 0.0
    - 0.154
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 14
  grasp:
  - - -0.0
    - -0.0
    - -1.0
    - -0.0010001094710065314
  - - 1.0
    - 0.0
    - -0.0
    - 0.0015870846606337516
  - - 0.0
    - -1.0
    - 0.0
    - 0.03744688618895157
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 6
  grasp:
  - - -0.9999194570804961
    - -0.012691704056028775
    - 0.0
    - -0.0010001094710065314
  - - -0.012691704056028775
    - 0.9999194570804961
    - 0.0
    - 0.0015870846606337516
  - - 0.0
    - 0.0
    - -1.0
    - 0.05240497204282864
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 2
  grasp:
  - - 0.479425538604203
    - 0.0
    - -0.8775825618903728
    - 0.0019208849301226363
  - - 0.8775825618903728
    - 0.0
    - 0.479425538604203
    - -9.849119555131736e-05
  - - 0.0
    - -1.0
    - 0.0
    - 0.034814738851506266
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 3
  grasp:
  - - -0.33277546981567546
    - 0.9430060904834902
    - 0.0
    - 0.0019208849301226363
  - - 0.9430060904834902
    - 0.33277546981567546
    - 0.0
    - -9.849119555131736e-05
  - - 0.0
    - 0.0
    - -1.0
    - 0.032722254180941504
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 3
  grasp:
  - - -0.17030149309541823
    - -0.9853920039504437
    - 0.0
    - -0.003975653898154519
  - - -0.9853920039504437
    - 0.17030149309541823
    - 0.0
    - -0.0187482382413003
  - - 0.0
    - 0.0
    - -1.0
    - 0.017
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 3
  grasp:
  - - -0.9931814589423673
    - 0.11657868421418584
    - 0.0
    - 0.008751577462596232
  - - 0.11657868421418584
    - 0.9931814589423673
    - 0.0
    - -0.013250404908668734
  - - 0.0
    - 0.0
    - -1.0
    - 0.017
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 2
  grasp:
  - - 0.11657868421418556
    - 0.9931814589423673
    - 0.0
    - 0.008751577462596232
  - - 0.9931814589423673
    - -0.11657868421418556
    - 0.0
    - -0.013250404908668734
  - - 0.0
    - 0.0
    - -1.0
    - 0.017
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 3
  grasp:
  - - -0.6790833421620448
    - -0.7340611789204133
    - 0.0
    - 0.03596883404210491
  - - -0.7340611789204133
    - 0.6790833421620448
    - 0.0
    - -0.048205498817439546
  - - 0.0
    - 0.0
    - -1.0
    - 0.017
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 6
  grasp:
  - - -0.6790833421620448
    - -0.7340611789204133
    - 0.0
    - -0.008334136540826279
  - - -0.7340611789204133
    - 0.6790833421620448
    - 0.0
    - -0.007220618816823801
  - - 0.0
    - 0.0
    - -1.0
    - 0.017
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
- count: 3
  grasp:
  - - 0.21461931063942405
    - -0.9766977789985285
    - 0.0
    - 0.030341322965641855
  - - -0.9766977789985285
    - -0.21461931063942405
    - 0.0
    - 0.005916793941015872
  - - 0.0
    - -0.0
    - -1.0
    - 0.06835723511630294
  - - 0.0
    - 0.0
    - 0.0
    - 1.0
  loc_h: 0.004
  ori_h: 0.3
