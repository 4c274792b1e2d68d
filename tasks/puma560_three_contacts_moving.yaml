# Park & Khatib 2008, §4.2 case 2 (Fig. 11): the static experiment with joint 4 on a sinusoid,
# so all three contacts slide; the link-3 contact point is re-estimated every servo tick.
schema_version: 1
extends: puma560_three_contacts_static
name: puma560_three_contacts_moving
description: >-
  Three contacts over two links while joint 4 follows a sinusoid (paper §4.2, moving case): the
  tips slide on the table and the board, the link-3 contact slides across the link.
motion:
  - name: link3_along_axis
    type: link_point_axis
    frame: link3
    contact: link3
    axis: [0.0, -1.0, 0.0]
    kp: 400.0
  - name: joint4
    type: joint
    joint: joint4
    kp: 400.0
    reference: {type: sine, amplitude: 0.15, frequency: 0.25, start: 0.3}   # [rad]
  - name: joint6                  # the tool roll, held (see the static scenario)
    type: joint
    joint: joint6
    kp: 100.0
plant:
  seed: 3
