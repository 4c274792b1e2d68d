# Park & Khatib 2008, §4.1 (Figs. 6-8): two contacts on one link.
# Two rigid bars on the PUMA560's end-effector press on a table (normal +z) and on a vertical
# board (normal -y). Contact forces are controlled first (strict priority); the remaining four
# DOF hold the tool orientation (3) and move the wrist point along x (1) in the null space.
schema_version: 1
name: puma560_two_contacts
description: >-
  Two contacts on the end-effector (paper §4.1): 10 N and 5 N force steps on the table and the
  board, one contact at a time, then a wrist-x sinusoid with the orientation held: both tips
  slide.
robot: puma560
initial_pose: two_contacts        # IK pose of robots/puma560/robot.yaml: both tips touching
duration: 10.0                    # [s]
control_rate: 500                 # [Hz], the paper's servo rate

environment:
  surfaces:
    - name: table
      point: [0.0, 0.0, 0.2]      # [m] a point on the plane
      normal: [0.0, 0.0, 1.0]     # out of the environment, toward the robot
      stiffness: 6000.0           # [N/m] scaled by plant.stiffness_scale (the real one is stiffer)
      damping: 100.0              # [N·s/m]
      friction: 0.25              # kinetic Coulomb coefficient
      static_friction: 0.35
      size: [0.9, 0.9]            # [m] drawn extent
    - name: board
      point: [0.0, 0.35, 0.0]
      normal: [0.0, -1.0, 0.0]
      stiffness: 6000.0
      damping: 100.0
      friction: 0.25
      static_friction: 0.35
      size: [0.9, 0.6]

contacts:
  - name: table                   # force channel name
    frame: table_tip              # the contact point is fixed on this frame ...
    geometry: table_tip           # ... and this sphere (robot.yaml) touches the surface
    surface: table
    point: auto                   # the sphere's point closest to the table, at the start
    stiffness: 6000.0             # k̂_s [N/m], the controller's spring model (paper: 6000)
    priority: 0                   # 0 is the highest
    sensor: wrist                 # measured by the wrist force sensor, projected on the normal
    force_controller: {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}
    reference:                    # [N], pressing is negative
      type: sequence
      segments:
        - {at: 0.0, value: -5.0}   # first contact
        - {at: 1.0, value: -15.0}  # a 10 N step to the 15 N press of Fig. 7
        - {at: 3.0, value: -10.0}
  - name: board
    frame: board_tip
    geometry: board_tip
    surface: board
    point: auto
    stiffness: 6000.0
    priority: 1
    sensor: wrist
    force_controller: {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}
    reference:
      type: sequence
      segments:
        - {at: 0.0, value: -5.0}
        - {at: 2.0, value: -15.0}
        - {at: 4.0, value: -10.0}

motion:                           # in the null space of the contacts
  - name: orientation
    type: frame_orientation
    frame: tool_flange
    kp: 400.0                     # [1/s²]; kd defaults to critical damping 2√kp
  - name: wrist_x
    type: frame_position
    frame: wrist_center
    axes: x
    kp: 400.0
    reference:                    # offset from the start position [m]
      - {type: sine, amplitude: 0.03, frequency: 0.25, start: 6.0}

controller:
  type: hqp                       # or analytic (eq. 25); both give the same torques
  contact_rank: {policy: damped}
  motion_rank: {policy: damped}
  qp_backend: daqp
  # each contact's friction, resolved from the six-axis wrist wrench, fed forward as a known
  # external force (J_tᵀ f_t beside J_cᵀ f̂_c in eqs. 11 and 23)
  friction_compensation: true

plant:
  physics_rate: 5000.0            # [Hz], zero-order hold on the 500 Hz torques
  stiffness_scale: 3.0            # the real contacts are stiffer than the controller believes
  mass_scale: 1.03                # 3 % heavier links than the controller's model
  joint_friction: {source: robot, scale: 0.1}
  noise:
    variance: 0.6                 # [N²] static, as measured in the paper (Fig. 8)
    sliding_variance: 100.0       # [N²] while sliding
    sliding_speed: 0.02           # [m/s] at which the full sliding variance is reached
  # the paper's JR3s: six-axis force/torque sensors, each contact's force resolved from the
  # wrench (wbc/force_control/wrench_estimation.py) instead of the sum of the tips' forces
  sensors: {type: six_axis, wrist_frame: tool_flange}
  seed: 1
