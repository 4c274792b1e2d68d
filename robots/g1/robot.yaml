name: g1
description: >-
  Unitree G1 humanoid (29 DoF, rev 1.0), floating base. URDF and meshes from
  example-robot-data (g1_description).
urdf: "example-robot-data:g1_description/urdf/g1_29dof_rev_1_0.urdf"
base: floating
frames:
  soles: [left_ankle_roll_link, right_ankle_roll_link]
  hands: [left_rubber_hand, right_rubber_hand]
notes: >-
  Torque limits come from the URDF <limit effort>. Humanoid control is a later issue.
