# Contact switches during a run (the ideal plant, so only the switches move anything): TALOS on
# both feet presses its right hand on the wall with a constant force, lets go of the wall and
# presses again, then unloads its left foot to 30 % of the robot's weight and loads it again.
# Every switch is a force ramp (a smoothstep over `ramp` seconds): the hand's desired force goes
# to zero and back, the left sole's normal-force bound down and back up, so no torque jumps.
# The centre of mass is held still (a sway starting at rest would itself step the torques).
schema_version: 1
extends: talos_hand_on_wall_ideal
name: talos_hand_on_wall_switch
description: >-
  TALOS hand on wall with contact switches: the hand released and engaged again, then the left
  foot unloaded to 30 % of the weight and loaded again, each over a 0.8 s force ramp.
duration: 6.0                     # [s]

contacts:
  - name: right_hand
    frame: gripper_right_base_link
    geometry: right_hand
    surface: wall
    point: auto
    stiffness: 10000.0            # k̂_s [N/m]
    sensor: wrist
    force_controller: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 0.03]}
    reference: {type: constant, value: -30.0}   # [N], pressing is negative

motion:
  - {name: com, type: com, level: 0, kp: 100.0, axes: xyz}
  - {name: torso, type: frame_orientation, frame: torso_2_link, level: 1, kp: 100.0}
  - name: hand_on_wall
    type: frame_position
    frame: gripper_right_base_link
    axes: yz
    level: 1
    kp: 100.0
  - {name: posture, type: posture, level: 2, kp: 30.0}

schedule:                         # at [s], ramp [s]; names are contacts or supports
  - {at: 0.5, release: right_hand, ramp: 0.8}     # desired force −30 → 0 N, then parked
  - {at: 1.9, engage: right_hand, ramp: 0.8}      # from the force there is back to −30 N
  - {at: 3.2, release: left_foot, ramp: 0.8, load: 0.3}  # bound → 30 % of the weight
  - {at: 4.6, engage: left_foot, ramp: 0.8}       # bound back to unbounded
