# Getting up after a fall: darwind's shipped get-up motions, and the pose they end in.
# darwind.motion.getup chooses one from the accelerometer once the robot lies still: face down
# -> getup_front, face up -> getup_back (as the ROBOTIS demo plays pages 10 and 11).
#
# Both start from the keyframes of the ROBOTIS framework's own pages ("f up", page 10, and
# "b up", page 11, of Data/motion_4096.bin), made symmetric (the mean of the two sides), kept
# inside darwind's joint limits (darwind/robot/joints.py; the ROBOTIS pages go up to 4 deg past
# the knee, elbow and hip-pitch limits, and the left shoulder only reaches -92 deg) and slowed
# where a pose moved faster than an MX-28 turns (330 deg/s; ROBOTIS asks up to 420). Each ends
# in the ROBOTIS walk-ready pose (page 9); the daemon then moves to the gait's offset posture.
# Proved on the physics robot through the daemon's loop: darwind experiment getup (docs/motions.md).
#
# Angles: joint-space degrees (darwind/robot/joints.py): arm and leg values mirror between the
# sides, so equal right and left values are a symmetric pose.

getup_front:
  doc: get up from lying face down (after ROBOTIS page 10)
  poses:
    # arms under the chest, hips and knees drawn in, head up
    - play_s: 0.2
      joints: {r_shoulder_pitch: -59.5, l_shoulder_pitch: -59.5, r_shoulder_roll: -20.0,
               l_shoulder_roll: -20.0, r_elbow: 65.0, l_elbow: 65.0, r_hip_yaw: 0.0,
               l_hip_yaw: 0.0, r_hip_roll: 0.0, l_hip_roll: 0.0, r_hip_pitch: -64.0,
               l_hip_pitch: -64.0, r_knee: 62.0, l_knee: 62.0, r_ankle_pitch: 25.0,
               l_ankle_pitch: 25.0, r_ankle_roll: -1.0, l_ankle_roll: -1.0, head_pan: 0.0,
               head_tilt: 40.0}
    # push the trunk up on the arms, thighs forward under it
    - play_s: 0.4
      joints: {r_shoulder_pitch: 23.5, l_shoulder_pitch: 23.5, r_hip_pitch: -96.0,
               l_hip_pitch: -96.0, r_knee: 91.0, l_knee: 91.0, r_ankle_pitch: 26.0,
               l_ankle_pitch: 26.0}
    # knees fully bent under the body, feet flat, arms swung back
    - play_s: 0.896
      joints: {r_shoulder_pitch: 32.5, l_shoulder_pitch: 32.5, r_shoulder_roll: -36.0,
               l_shoulder_roll: -36.0, r_elbow: -61.5, l_elbow: -61.5, r_hip_pitch: -93.5,
               l_hip_pitch: -93.5, r_knee: 127.5, l_knee: 127.5, r_ankle_pitch: 74.0,
               l_ankle_pitch: 74.0, r_ankle_roll: 0.0, l_ankle_roll: 0.0}
    # squatting on the feet: weight back over the soles
    - play_s: 1.0
      joints: {r_shoulder_pitch: 15.5, l_shoulder_pitch: 15.5, r_hip_pitch: -96.0,
               l_hip_pitch: -96.0, r_knee: 125.5, l_knee: 125.5, r_ankle_pitch: 52.0,
               l_ankle_pitch: 52.0}
    # stand: the ROBOTIS walk-ready pose (page 9)
    - play_s: 1.0
      joints: &walk_ready
              {r_shoulder_pitch: -45.0, l_shoulder_pitch: -45.0, r_shoulder_roll: -17.5,
               l_shoulder_roll: -17.5, r_elbow: 29.5, l_elbow: 29.5, r_hip_yaw: 0.0,
               l_hip_yaw: 0.0, r_hip_roll: 0.5, l_hip_roll: 0.5, r_hip_pitch: -36.0,
               l_hip_pitch: -36.0, r_knee: 53.0, l_knee: 53.0, r_ankle_pitch: 30.0,
               l_ankle_pitch: 30.0, r_ankle_roll: -1.0, l_ankle_roll: -1.0, head_pan: 0.0,
               head_tilt: 10.0}

getup_back:
  doc: get up from lying face up (after ROBOTIS page 11)
  poses:
    # legs drawn in, head up: close to the safe state's crouch, so the first move is short
    - play_s: 0.2
      joints: {r_shoulder_pitch: -48.0, l_shoulder_pitch: -48.0, r_shoulder_roll: -18.0,
               l_shoulder_roll: -18.0, r_elbow: 29.0, l_elbow: 29.0, r_hip_yaw: 0.0,
               l_hip_yaw: 0.0, r_hip_roll: 0.0, l_hip_roll: 0.0, r_hip_pitch: -89.0,
               l_hip_pitch: -89.0, r_knee: 104.0, l_knee: 104.0, r_ankle_pitch: 37.0,
               l_ankle_pitch: 37.0, r_ankle_roll: -1.0, l_ankle_roll: -1.0, head_pan: 0.0,
               head_tilt: 40.0}
    # arms up past the head onto the floor behind, elbows bent
    - play_s: 0.6
      joints: {r_shoulder_pitch: -147.0, l_shoulder_pitch: -91.0, r_shoulder_roll: -38.0,
               l_shoulder_roll: -38.0, r_elbow: 57.0, l_elbow: 57.0}
    # elbows straight: the trunk lifts off the floor
    - play_s: 0.4
      joints: {r_elbow: -1.0, l_elbow: -1.0, r_ankle_pitch: 34.0, l_ankle_pitch: 34.0}
    # push up on the hands, legs out: sitting up
    - play_s: 0.688
      pause_s: 0.2
      joints: {r_shoulder_pitch: -132.5, l_shoulder_pitch: -91.0, r_shoulder_roll: -20.0,
               l_shoulder_roll: -20.0, r_elbow: -53.0, l_elbow: -53.0, r_hip_pitch: 25.0,
               l_hip_pitch: 25.0, r_knee: 58.5, l_knee: 58.5, r_ankle_pitch: 0.0,
               l_ankle_pitch: 0.0}
    # feet drawn under the hips, arms swing forward
    - play_s: 0.6
      pause_s: 0.4
      joints: {r_shoulder_pitch: -81.5, l_shoulder_pitch: -81.5, r_shoulder_roll: -34.0,
               l_shoulder_roll: -34.0, r_elbow: -76.5, l_elbow: -76.5, r_knee: 98.5,
               l_knee: 98.5, r_ankle_pitch: 70.0, l_ankle_pitch: 70.0}
    # weight over the feet: arms forward, head down
    - play_s: 0.8
      pause_s: 0.2
      joints: {r_shoulder_pitch: 29.5, l_shoulder_pitch: 29.5, r_knee: 88.5, l_knee: 88.5,
               r_ankle_pitch: 76.0, l_ankle_pitch: 76.0, head_tilt: -19.5}
    # stand: the ROBOTIS walk-ready pose (page 9)
    - play_s: 1.0
      joints: *walk_ready

walk_ready:
  doc: the ROBOTIS walk-ready pose (page 9), in which both get-ups end
  poses:
    - play_s: 1.0
      joints: *walk_ready
