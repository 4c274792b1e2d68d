# Park & Khatib 2008, §4.2 case 1 (Figs. 9-10): three contacts over two links, no motion.
# Contact 1 on link 3 (normal to the link), contacts 2-3 the end-effector tips on the table and
# the board. Square waves -5 <-> -15 N on one contact at a time, the others held at -5 N.
schema_version: 1
name: puma560_three_contacts_static
description: >-
  Three contacts on link 3 and the end-effector (paper §4.2, static case): square waves between
  -5 N and -15 N on one contact at a time while the others hold -5 N; motion holds the link-3
  contact position along the link and joint 4.
robot: puma560
initial_pose: three_contacts
duration: 8.6
control_rate: 500

environment:
  surfaces:
    # The surface beside link 3 (with an environment-mounted force sensor). It is the plane of
    # robot.yaml's three_contacts experiment tilted by 5° about the axis normal to the forearm,
    # so that it touches the forearm capsule at one point, its wrist end, instead of along a
    # line: a line contact would leave the contact point along the link undefined.
    - name: link3_surface
      point: [0.613225247, 0.13466611, 0.518283583]
      normal: [-0.946858836, 0.023904758, -0.32075989]
      stiffness: 6000.0
      damping: 100.0
      friction: 0.2
      static_friction: 0.3
      size: [0.3, 0.5]
    - name: table
      point: [0.0, 0.0, 0.2]
      normal: [0.0, 0.0, 1.0]
      stiffness: 6000.0
      damping: 100.0
      friction: 0.25
      static_friction: 0.35
      size: [0.9, 0.9]
    - name: board
      point: [0.0, 0.35, 0.0]
      normal: [0.0, -1.0, 0.0]
      stiffness: 3000.0
      damping: 100.0
      friction: 0.25
      static_friction: 0.35
      size: [0.9, 0.6]

contacts:
  - name: link3
    frame: link3
    geometry: forearm             # the capsule of link 3 (robot.yaml)
    surface: link3_surface
    point: auto
    estimate_point: true          # re-estimated every tick from the link and surface geometry
    stiffness: 6000.0
    priority: 0
    sensor: environment           # a force sensor under the surface, projected on its normal
    # The AOB sees the fused reading (below), nearly free of the sliding noise, so its
    # disturbance state may adapt 10x faster than on the raw reading (q_p 0.3 instead of 0.03);
    # its noise variance comes from the innovation, which a commanded step does not inflate.
    force_controller:
      {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.3], noise_source: innovation}
    # Fuse the reading with the contact deflection from the encoders, the friction of the other
    # contacts on the same sensor included (wbc.force_control.fusion): the sensor calibrates
    # the model (stiffness, damping, friction, offset) on line, the model carries the fast part.
    fusion: {type: deflection}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -5.0}
        - {at: 1.0, signal: {type: square, first: -15.0, second: -5.0, period: 1.2}}
        - {at: 3.4, value: -5.0}
  - name: table
    frame: table_tip
    geometry: table_tip
    surface: table
    point: auto
    stiffness: 6000.0
    priority: 1
    sensor: wrist
    force_controller:
      {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.3], noise_source: innovation}
    fusion: {type: deflection}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -5.0}
        - {at: 3.4, signal: {type: square, first: -15.0, second: -5.0, period: 1.2}}
        - {at: 5.8, value: -5.0}
  - name: board
    frame: board_tip
    geometry: board_tip
    surface: board
    point: auto
    stiffness: 3000.0             # the paper's k_s,3
    priority: 2
    sensor: wrist
    force_controller:
      {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.3], noise_source: innovation}
    fusion: {type: deflection}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -5.0}
        - {at: 5.8, signal: {type: square, first: -15.0, second: -5.0, period: 1.2}}
        - {at: 8.2, value: -5.0}

motion:
  - name: link3_along_axis        # hold the link-3 contact position along the link (Z3)
    type: link_point_axis
    frame: link3
    contact: link3                # follows the re-estimated contact point
    axis: [0.0, -1.0, 0.0]        # the forearm axis in link-3 coordinates
    kp: 400.0
  - name: joint4
    type: joint
    joint: joint4
    kp: 400.0
    reference: 0.0                # [rad] offset from the start angle: held
  # The paper names two of the three null-space DOF. The third is the tool roll: joint 6 moves
  # neither tip along its normal, so without a task it would drift freely. It is held.
  - name: joint6
    type: joint
    joint: joint6
    kp: 100.0

controller:
  type: hqp
  contact_rank: {policy: damped}
  motion_rank: {policy: damped}
  qp_backend: daqp
  # each contact's friction, resolved from the six-axis wrist wrench, fed forward as a known
  # external force (J_tᵀ f_t beside J_cᵀ f̂_c in eqs. 11 and 23)
  friction_compensation: true

plant:
  physics_rate: 5000.0
  stiffness_scale: 3.0
  mass_scale: 1.03
  joint_friction: {source: robot, scale: 0.1}
  noise: {variance: 0.6, sliding_variance: 100.0, sliding_speed: 0.02}
  # the paper's JR3s: six-axis force/torque sensors, each contact's force resolved from the
  # wrench (wbc/force_control/wrench_estimation.py) instead of the sum of the tips' forces
  sensors: {type: six_axis, wrist_frame: tool_flange}
  seed: 2
