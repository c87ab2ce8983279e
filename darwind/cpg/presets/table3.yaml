# Table 3 of Matos & Santos (2014): straight walking, compared with ZMP walking (section 4.5).
# Amplitudes and offsets in degrees (joint space: darwind/cpg/conventions.py), omega in rad/s.
# The table prints O_hRoll = +1.5 and O_aRoll = -1.5; the legs are angled inward instead (hip
# roll -1.5, ankle roll +1.5 keeps the sole flat), see table1.yaml.
description: "Table 3: straight walking (the ZMP comparison)"
params:
  A_balancing: 14
  A_hip: 15
  A_knee: 30
  A_yield: 0
  A_rotation: 0
  A_compass: 11
  A_turn: 0
  omega: 4.9
  k: 1
  O_hip_yaw: 0
  O_hip_roll: -1.5
  O_hip_pitch: -25
  O_knee: 40
  O_ankle_roll: 1.5
  O_ankle_pitch: 20
