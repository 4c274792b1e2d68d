name: talos
description: >-
  PAL Robotics TALOS humanoid (reduced model: arms without fingers), floating base.
  URDF and meshes from example-robot-data (talos_data, talos_reduced.urdf).
urdf: "example-robot-data:talos_data/robots/talos_reduced.urdf"
base: floating
tools:
  left_hand: {frame: gripper_left_base_link, radius: 0.0}
  right_hand: {frame: gripper_right_base_link, radius: 0.0}
frames:
  soles: [left_sole_link, right_sole_link]
  hands: [gripper_left_base_link, gripper_right_base_link]
poses:
  half_sitting:
    leg_left_1_joint: 0.0
    leg_left_2_joint: 0.0
    leg_left_3_joint: -0.411354
    leg_left_4_joint: 0.859395
    leg_left_5_joint: -0.448041
    leg_left_6_joint: -0.001708
    leg_right_1_joint: 0.0
    leg_right_2_joint: 0.0
    leg_right_3_joint: -0.411354
    leg_right_4_joint: 0.859395
    leg_right_5_joint: -0.448041
    leg_right_6_joint: -0.001708
    torso_1_joint: 0.0
    torso_2_joint: 0.006761
    arm_left_1_joint: 0.25847
    arm_left_2_joint: 0.173046
    arm_left_3_joint: -0.0002
    arm_left_4_joint: -0.525366
    arm_right_1_joint: -0.25847
    arm_right_2_joint: -0.173046
    arm_right_3_joint: 0.0002
    arm_right_4_joint: -0.525366
notes: >-
  Torque limits come from the URDF <limit effort>. The humanoid controllers are a later issue;
  the model layer already handles the free-flyer root (nv = 6 + actuated joints).
