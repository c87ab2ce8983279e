# darwind daemon configuration: the built-in defaults, written here only. `darwind run --config
# FILE` merges FILE over this one (give only what differs). The schema, with ranges and units, is
# darwind/config.py.
feet: optional           # foot boards: optional | required | off (docs/hardware.md)
bus:
  latency_ms: 3.0        # USB margin per transaction (FTDI latency timer at 1 ms; a longer
                         # timer found on the port is added)
  device_delay_us: 30.0  # per reply: Return Delay Time 0 + turnaround (AX-12: 18-24 us)
  boot_wait_s: 0.3       # after switching DXL power on (ROBOTIS: 300 ms)
loop:
  rate_hz: 125.0         # the ROBOTIS motion timer's 8 ms
  realtime_priority: 40  # SCHED_FIFO when permitted (the systemd unit grants it); 0 = off
  stale_cycles: 10       # 80 ms without an answer from a device stops the walk
startup:
  move_s: 3.0            # slow move from wherever the servos are to standing
  max_joint_speed_dps: 60.0
  # Written to every servo at start-up (by SYNC_WRITE to the servo IDs) and read back, so that
  # nothing a previous program left behind survives. ROBOTIS's values: docs/hardware.md.
  p_gain: 32             # legs and head (ROBOTIS JointData default, Walking's legs)
  arm_p_gain: 8          # arms (ROBOTIS Walking: a fall does not strip the arm gears)
  i_gain: 0
  d_gain: 0
  torque_limit: 1023     # 100 %: what a servo powers up with (Max Torque, factory 1023)
  moving_speed: 0        # no limit (ROBOTIS MotionManager::SetEnable)
gait:
  preset: table2         # the paper's real-robot parameters
  engine: cpg            # cpg: the paper's CPG; zmp: the ZMP walker (docs/zmp.md)
safety:
  safe_state: crouch     # crouch: hold a low posture; torque_off: limp
  safe_move_s: 0.6
  shutdown_timeout_s: 8.0
  fall_forward_g: -0.953 # ROBOTIS: 390 counts
  fall_backward_g: 0.531 # ROBOTIS: 580 counts
  fall_side_g: 0.75
  fall_window_cycles: 5  # 40 ms of averaging; the framework's 240 ms would miss the 250 ms budget
  low_voltage_v: 10.5    # reported (a fault, nothing stops): a 3-cell LiPo at 3.5 V a cell
  battery_cutoff_v: 10.0 # 3.33 V a cell: finish the step, crouch, torque off; 0 = off
  battery_cutoff_hold_s: 5.0   # held this long (after a 0.5 s smoothing): a step's dip is not
  battery_resume_v: 11.0 # the cut-off clears here: charged, or the 12 V supply plugged in
fall:
  recover: command       # after a fall: off | command (darwinctl getup) | auto (docs/motions.md)
motion:
  files: []              # motion files over the shipped ones, e.g. [/etc/darwind/motions.yaml]
head:                    # ROBOTIS config.ini [Head Pan/Tilt]; `calibrate import-ini` reads it
  pan_limits_deg: [-70.0, 70.0]   # right, left: the ROBOTIS Head code's defaults
  tilt_limits_deg: [-20.0, 40.0]  # bottom, top: head_tilt's safe range stops at -20.4
  home_deg: [0.0, 10.0]           # pan, tilt: Head.cpp's tilt_home
ball_follow:
  compass_horizon: 12.0  # gaze at the horizon -> A_compass 12
  compass_feet: 0.0      # gaze at the feet -> 0
  compass_min: 4.0       # but at least 4 while following: Table 2 makes 0.4 cm/s at 2 (physics)
  arrive_below_deg: -5.0 # head at its lowest tilt, ball 5 deg below the centre: at the feet, stop
  turn_full: 15.0        # pan +-90 deg -> A_turn +-15
  pan_full_deg: 90.0
  lost_frames: 10        # ROBOTIS BallFollower's NoBallMaxCount
buttons:                 # the CM-730's MODE and START, as the ROBOTIS demo uses them
  enabled: true
  debounce_s: 0.03       # the firmware reads the contacts raw; 30 ms of bounce is typical
  long_press_s: 2.0      # START held this long: the safe state, like estop
  modes: [idle, walk, ball_follow]   # MODE cycles these; the back panel shows which
  # an entry may be a motion, motion:NAME (no space after the colon): START plays it once from
  # where the robot stands (not while walking), START again or MODE stops it where it is;
  # NAME must be a shipped motion or one of motion.files, e.g. [idle, walk, motion:walk_ready]
leds:                    # the CM-730's LEDs; colours are [red, green, blue], 0..255
  enabled: true
  ready: [0, 255, 0]     # eyes: standing ready (blinking while standing up)
  walking: [0, 0, 255]   # eyes: walking
  fault: [255, 255, 0]   # eyes: a fault is active
  safe: [255, 0, 0]      # eyes: the safe state (blinking: the battery cut-off)
  ball: [255, 128, 0]    # head: vision sees the ball (the framework's ball orange)
socket:
  allow_uids: []
  allow_gids: []
  max_clients: 8
  rate: 50.0
