# Table 1 of Matos & Santos (2014): tuning the DARwIn-OP in simulation (section 4.1).
# Amplitudes and offsets in degrees (joint space: darwind/cpg/conventions.py), omega in rad/s.
# The table prints O_hRoll = +1.5 and O_aRoll = -1.5; the prose and Fig. 4 angle the legs
# inward, which in our joint space is hip roll -1.5 with ankle roll +1.5 (flat sole:
# ankle_roll = -hip_roll). The table gives A_compass as a range, 0 ... 13.7; 8 is the value its
# turning experiments used (Fig. 8). It gives no k and no A_rotation: k = 1 as in Tables 2 and 3,
# and pelvis rotation off.
description: "Table 1: tuning in simulation (A_compass 8 of the 0 ... 13.7 range)"
params:
  A_balancing: 11
  A_hip: 15
  A_knee: 30
  A_yield: 2
  A_rotation: 0
  A_compass: 8
  A_turn: 0
  omega: 4.9
  k: 1
  O_hip_yaw: 0
  O_hip_roll: -1.5
  O_hip_pitch: -25
  O_knee: 40
  O_ankle_roll: 1.5
  O_ankle_pitch: 20
