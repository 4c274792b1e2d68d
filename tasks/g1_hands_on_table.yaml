# Unitree G1 leans on a table with both hands: each hand's normal force steps in turn at the top
# of the hierarchy while the centre of mass shifts toward the table below them; the feet are
# rigid supports with pose feedback and the soles' contact-wrench cones.
schema_version: 1
name: g1_hands_on_table
description: >-
  G1 on both feet leaning on a table with both hands: the hands' forces step in turn between
  -10 and -25 N, the CoM shifts 2 cm toward the table.
robot: g1
initial_pose: hands_on_table      # PlaCo IK pose of robots/g1/robot.yaml (with its base pose)
duration: 10.0                    # [s]
control_rate: 500                 # [Hz]
fall_fraction: 0.8

environment:
  surfaces:
    - name: floor
      point: [0.0, 0.0, 0.0]
      normal: [0.0, 0.0, 1.0]
      stiffness: 100000.0         # [N/m] per sole corner
      damping: 1000.0
      friction: 0.8
      size: [3.0, 3.0]
    - name: table
      point: [0.45, 0.0, 0.7]
      normal: [0.0, 0.0, 1.0]
      stiffness: 5000.0           # [N/m]
      damping: 30.0
      friction: 0.3
      size: [0.5, 0.9]

supports:
  - {name: left_foot, frame: left_sole, geometry: left_foot, surface: floor, kp: 100.0}
  - {name: right_foot, frame: right_sole, geometry: right_foot, surface: floor, kp: 100.0}

contacts:
  - name: left_hand
    frame: left_rubber_hand
    geometry: left_hand
    surface: table
    point: auto
    stiffness: 5000.0
    priority: 0
    sensor: wrist
    # q_p = 1 (the AOB's default): its active state absorbs a surface 3× stiffer than k̂_s
    # within 1.5× t_s (q_p = 0.03, slower, left the slowest steps at 1.5-1.6× t_s)
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 1.0]}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -10.0}
        - {at: 1.0, value: -25.0}
        - {at: 3.0, value: -10.0}
        - {at: 5.0, value: -25.0}
        - {at: 7.0, value: -10.0}
  - name: right_hand
    frame: right_rubber_hand
    geometry: right_hand
    surface: table
    point: auto
    stiffness: 5000.0
    priority: 1
    sensor: wrist
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 1.0]}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -10.0}
        - {at: 2.0, value: -25.0}
        - {at: 4.0, value: -10.0}
        - {at: 6.0, value: -25.0}
        - {at: 8.0, value: -10.0}

motion:
  - name: com
    type: com
    level: 0
    kp: 400.0                     # [1/s²] stiff: G1 is light, unmodelled floor forces matter
    reference:                    # toward the table [m]: a half-cosine from 0 to 2 cm over
      - type: sequence            # 0.5-2.5 s, so the CoM starts and stops with zero velocity
        segments:
          - {at: 0.0, value: 0.0}
          - {at: 0.5, signal: {type: sine, amplitude: 0.01, frequency: 0.25, phase: -1.5707963267948966, offset: 0.01}}
          - {at: 2.5, value: 0.02}
      - 0.0
      - 0.0
  - name: torso
    type: frame_orientation
    frame: torso_link
    level: 1
    kp: 100.0
  - name: left_hand_on_table
    type: frame_position
    frame: left_rubber_hand
    axes: xy
    level: 1
    kp: 100.0
  - name: right_hand_on_table
    type: frame_position
    frame: right_rubber_hand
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
