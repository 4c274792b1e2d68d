# TALOS stands on both feet and presses its right hand on a wall in front of it (the paper's
# force control on a humanoid). Levels, highest first: the hand's normal force (the contact row),
# the centre of mass, the torso orientation and the hand's position on the wall, the posture.
# The feet are rigid supports: held in place with pose feedback, their wrenches kept inside the
# soles' contact-wrench cones. The robot first leans 4 cm toward the wall: the hand's push (up to
# 60 N at ≈ 1.1 m) would otherwise move the soles' centre of pressure ≈ 7.5 cm back, onto the
# heels, where the compliant floor lets the feet tilt.
schema_version: 1
name: talos_hand_on_wall
description: >-
  TALOS on both feet, right hand on a wall: a square wave of the hand's normal force between
  -20 and -60 N at the top priority while the centre of mass, leaning 4 cm toward the wall,
  sways ±3 cm sideways below it, torso and posture lower.
robot: talos
initial_pose: hand_on_wall        # PlaCo IK pose of robots/talos/robot.yaml (with its base pose)
duration: 10.0                    # [s]
control_rate: 500                 # [Hz]
fall_fraction: 0.8                # stop (exit 1) if the pelvis sinks below 80 % of its start height

environment:
  surfaces:
    - name: floor
      point: [0.0, 0.0, 0.0]
      normal: [0.0, 0.0, 1.0]
      stiffness: 200000.0         # [N/m] per sole corner
      damping: 2000.0             # [N·s/m]
      friction: 0.8
      size: [3.0, 3.0]
    - name: wall
      point: [0.5, -0.65, 1.0]
      normal: [-1.0, 0.0, 0.0]    # toward the robot
      stiffness: 10000.0          # [N/m] scaled by plant.stiffness_scale
      damping: 50.0
      friction: 0.3
      size: [1.2, 2.0]

supports:
  - name: left_foot
    frame: left_sole_link
    geometry: left_foot           # the sole's corners (robot.yaml) touch the floor in the plant
    surface: floor
    type: plane                   # the full contact-wrench cone of the sole
    friction: 0.6
    kp: 100.0                     # [1/s²] pose feedback: a drifting or tilting foot is corrected
  - name: right_foot
    frame: right_sole_link
    geometry: right_foot
    surface: floor
    type: plane
    friction: 0.6
    kp: 100.0

contacts:
  - name: right_hand
    frame: gripper_right_base_link
    geometry: right_hand
    surface: wall
    point: auto
    stiffness: 10000.0            # k̂_s [N/m]
    sensor: wrist
    # q_p = 1 (the AOB's default): its active state absorbs a surface 3× stiffer than k̂_s
    # within 1.5× t_s (q_p = 0.03, slower, left the slowest steps at 1.5-1.6× t_s)
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 1.0]}
    reference:                    # [N], pressing is negative
      type: sequence
      segments:
        - {at: 0.0, value: -20.0}
        - {at: 1.0, value: -60.0}
        - {at: 2.5, value: -20.0}
        - {at: 4.0, value: -60.0}
        - {at: 5.5, value: -20.0}
        - {at: 7.0, value: -60.0}
        - {at: 8.5, value: -20.0}

motion:
  - name: com
    type: com
    level: 0
    kp: 100.0
    axes: xyz
    reference:                    # offsets from the start [m]
      - type: sequence            # x: lean 4 cm toward the wall over the first second (a
        segments:                 # half-cosine: no velocity jump), so the sole's centre of
          - {at: 0.0, signal: {type: sine, amplitude: 0.02, frequency: 0.5, phase: -1.5707963267948966, offset: 0.02}}
          - {at: 1.0, value: 0.04}  # pressure stays near its middle under the 20-60 N push
      - type: sequence            # y: ±3 cm sway at 0.2 Hz from 0.5 s; its first quarter is a
        segments:                 # half-cosine to +3 cm, then the sine itself (no velocity jump)
          - {at: 0.0, value: 0.0}
          - {at: 0.5, signal: {type: sine, amplitude: 0.015, frequency: 0.4, phase: -1.5707963267948966, offset: 0.015}}
          - {at: 1.75, signal: {type: sine, amplitude: 0.03, frequency: 0.2, phase: 1.5707963267948966}}
      - 0.0
  - name: torso
    type: frame_orientation
    frame: torso_2_link
    level: 1
    kp: 100.0
  - name: hand_on_wall
    type: frame_position          # the hand's point on the wall (tangent directions)
    frame: gripper_right_base_link
    axes: yz
    level: 1
    kp: 100.0
  - name: posture
    type: posture
    level: 2
    kp: 30.0

controller:
  type: hqp                       # or analytic: the same torques where no inequality binds
  contact_rank: {policy: damped}
  motion_rank: {policy: damped}

plant:
  physics_rate: 5000.0
  stiffness_scale: 3.0            # the real wall is stiffer than the controller believes
  mass_scale: 1.05                # 5 % heavier links
  noise:
    variance: 0.6                 # [N²] the paper's sensor noise
    sliding_variance: 100.0
    sliding_speed: 0.02
  seed: 1
