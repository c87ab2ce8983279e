# The paper's six motion primitives (Matos & Santos 2014, section 3.5), as data.
#
# A primitive adds a profile p(phi) to joints of each leg, driven by that leg's own phase phi:
#   sinusoid:  p = A * weight * cos(phi + psi)
#   bell:      p = A * weight * exp(-x^2 / (2 sigma^2)),  x = phi + psi wrapped to [-pi, pi)
# and its forcing term in Eq. 2 is dp/dphi * dphi/dt. Angles (psi, sigma) are numbers in radians
# or expressions like "pi/2", "-pi", "2*pi/3".
#
# Keys of a primitive:
#   shape          sinusoid | bell
#   amplitude      the amplitude parameter (darwind.cpg.params.PARAMS, or declared under
#                  'amplitudes:' below) that a plain number weight multiplies
#   psi            phase shift
#   sigma          width, bells only
#   joints         joint: weight (times 'amplitude'), or joint: {amplitude name: weight, ...}
#                  for a joint driven by a sum of amplitudes; joint names and signs:
#                  darwind/cpg/conventions.py
#   parallel_feet  true: add ankle_pitch = +(hip_pitch + knee) and ankle_roll = -hip_roll of this
#                  primitive, so the soles stay parallel to the pelvis (ankles then not listed)
#   right_sign     +1 (default) or -1: the right leg's weights are multiplied by it, for
#                  primitives that are mirrored between the legs
#   enabled        false switches the primitive off (default true)
#   description    free text
#
# A set may also declare new amplitude parameters for its primitives:
#   amplitudes:
#     A_name: {min: ..., max: ..., default: ..., description: "..."}     (degrees)
#
# Signs below are in our joint space, not the paper's printed equations: see conventions.py for
# turning (weight -1) and pelvis rotation (right_sign -1), docs/cpg.md for the ankle rule.
primitives:
  balancing:
    description: "Eq. 5-6: sway the body over the stance foot (hip and ankle roll)"
    shape: sinusoid
    amplitude: A_balancing
    psi: 0
    joints: {hip_roll: 1}
    parallel_feet: true

  flexion:
    description: "Eq. 7-9: shorten the leg during swing for foot clearance"
    shape: bell
    psi: 0
    sigma: pi/6
    joints:
      hip_pitch: {A_hip: -1}
      knee: {A_knee: 1}
    parallel_feet: true

  compass:
    description: "Eq. 10-11: swing the leg forward in swing and push it back in stance"
    shape: sinusoid
    amplitude: A_compass
    psi: pi/2
    joints: {hip_pitch: 1}
    parallel_feet: true

  turning:
    description: "Eq. 12: twist the hips during stance; + A_turn turns left"
    shape: sinusoid
    amplitude: A_turn
    psi: pi/2
    joints: {hip_yaw: -1}

  knee_yield:
    description: "Eq. 13-15: yield at the knee at mid-stance (Eq. 13 is hip pitch)"
    shape: sinusoid
    amplitude: A_yield
    psi: pi
    joints: {hip_pitch: -1, knee: 2}
    parallel_feet: true

  pelvis_rotation:
    description: "Eq. 16: twist the pelvis, stance-side hip forward while the other leg swings"
    shape: sinusoid
    amplitude: A_rotation
    psi: pi/2
    joints: {hip_yaw: 1}
    right_sign: -1
