# The paper's three-contact case (§4.2) on a humanoid: TALOS rests its left forearm (a link, not
# an end effector) on a table and presses its right hand on a wall, both forces controlled at
# the top of the hierarchy, while it stands on both feet (rigid supports) and its centre of mass
# moves below them. Square waves on one contact at a time, the other held.
schema_version: 1
name: talos_forearm_and_hand
description: >-
  TALOS with the left forearm on a table and the right hand on a wall, both force-controlled
  (steps on one contact at a time), feet supported, the CoM swaying sideways.
robot: talos
initial_pose: forearm_and_hand    # PlaCo IK pose of robots/talos/robot.yaml (with its base pose)
duration: 10.0                    # [s]
control_rate: 500                 # [Hz]
fall_fraction: 0.8

environment:
  surfaces:
    - name: floor
      point: [0.0, 0.0, 0.0]
      normal: [0.0, 0.0, 1.0]
      stiffness: 200000.0         # [N/m] per sole corner
      damping: 2000.0
      friction: 0.8
      size: [3.0, 3.0]
    - name: table
      point: [0.4, 0.35, 0.95]
      normal: [0.0, 0.0, 1.0]
      stiffness: 10000.0          # [N/m]
      damping: 50.0
      friction: 0.3
      size: [0.6, 0.5]
    - name: wall
      point: [0.5, -0.65, 1.0]
      normal: [-1.0, 0.0, 0.0]
      stiffness: 10000.0
      damping: 50.0
      friction: 0.3
      size: [1.2, 2.0]

supports:
  - {name: left_foot, frame: left_sole_link, geometry: left_foot, surface: floor, kp: 100.0}
  - {name: right_foot, frame: right_sole_link, geometry: right_foot, surface: floor, kp: 100.0}

contacts:
  - name: left_forearm            # a point of the forearm link on the table
    frame: arm_left_5_link
    geometry: left_forearm
    surface: table
    point: auto
    stiffness: 10000.0
    priority: 0
    sensor: environment           # a force plate under the table
    estimate_point: true          # the capsule rolls: re-estimate the point every tick
    # q_p = 1 (the AOB's default): its active state absorbs a surface 3× stiffer than k̂_s
    # within 1.5× t_s (q_p = 0.03, slower, left the slowest steps at 1.5-1.6× t_s)
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 1.0]}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -20.0}
        - {at: 1.0, value: -40.0}
        - {at: 3.0, value: -20.0}
        - {at: 5.0, value: -40.0}
        - {at: 7.0, value: -20.0}
  - name: right_hand
    frame: gripper_right_base_link
    geometry: right_hand
    surface: wall
    point: auto
    stiffness: 10000.0
    priority: 1
    sensor: wrist
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 1.0]}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -20.0}
        - {at: 2.0, value: -40.0}
        - {at: 4.0, value: -20.0}
        - {at: 6.0, value: -40.0}
        - {at: 8.0, value: -20.0}

motion:
  - name: com
    type: com
    level: 0
    kp: 100.0
    reference:                    # y: ±2 cm sideways at 0.2 Hz from 0.5 s; its first quarter
      - 0.0                       # a half-cosine to +2 cm, then the sine (no velocity jump).
      - type: sequence            # Sideways, not forward: the forearm lies along x, and a CoM
        segments:                 # moving forward pitches it, lifting its wrist end 1 cm off
          - {at: 0.0, value: 0.0} # the table and dropping it back (its contact point jumps)
          - {at: 0.5, signal: {type: sine, amplitude: 0.01, frequency: 0.4, phase: -1.5707963267948966, offset: 0.01}}
          - {at: 1.75, signal: {type: sine, amplitude: 0.02, frequency: 0.2, phase: 1.5707963267948966}}
      - 0.0
  - name: torso
    type: frame_orientation
    frame: torso_2_link
    level: 1
    kp: 100.0
  - name: hand_on_wall
    type: frame_position
    frame: gripper_right_base_link
    axes: yz
    level: 1
    kp: 100.0
  - name: forearm_on_table        # the forearm's middle held where it lies (tangent axes):
    type: frame_position          # without it the forearm follows the moving CoM and
    frame: arm_left_5_link        # stick-slips on the table (friction 0.3)
    point: [0.0, 0.0, 0.09]
    axes: xy
    level: 1
    kp: 100.0
  - name: posture
    type: posture
    level: 2
    kp: 30.0

controller:
  type: hqp
  contact_rank: {policy: damped}
  motion_rank: {policy: damped}

plant:
  physics_rate: 5000.0
  stiffness_scale: 3.0
  mass_scale: 1.05
  noise: {variance: 0.6, sliding_variance: 100.0, sliding_speed: 0.02}
  seed: 1
