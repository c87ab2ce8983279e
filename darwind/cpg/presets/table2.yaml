# Table 2 of Matos & Santos (2014): the real DARwIn-OP walking forward (section 4.2).
# Amplitudes and offsets in degrees (joint space: darwind/cpg/conventions.py), omega in rad/s.
# The table prints O_hRoll = +1 and O_aRoll = -1; the legs are angled inward instead (hip roll -1,
# ankle roll +1 keeps the sole flat), see table1.yaml.
description: "Table 2: the real DARwIn-OP walking forward"
params:
  A_balancing: 10
  A_hip: 20
  A_knee: 40
  A_yield: 2
  A_rotation: 10
  A_compass: 9
  A_turn: 0
  omega: 5.236
  k: 1
  O_hip_yaw: 0
  O_hip_roll: -1
  O_hip_pitch: -30
  O_knee: 40
  O_ankle_roll: 1
  O_ankle_pitch: 20
