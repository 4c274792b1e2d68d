# The ideal variant of the moving three-contact experiment: plant = controller model.
schema_version: 1
extends: puma560_three_contacts_moving
name: puma560_three_contacts_moving_ideal
description: >-
  Three sliding contacts with an ideal plant: decoupling holds while joint 4 moves.
# the plant is the controller's model: nothing to tell apart, so the wrist sensor stays the
# force sum of the earlier results and nothing is fed forward
controller: {friction_compensation: false}
plant:
  ideal: true
  sensors: {type: force}
