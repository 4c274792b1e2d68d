# The ideal variant of the static three-contact experiment: plant = controller model.
schema_version: 1
extends: puma560_three_contacts_static
name: puma560_three_contacts_static_ideal
description: >-
  Three contacts over two links, static, with an ideal plant: the square wave on one contact
  leaves the two others untouched.
# the plant is the controller's model: nothing to tell apart, so the wrist sensor stays the
# force sum of the earlier results and nothing is fed forward
controller: {friction_compensation: false}
plant:
  ideal: true
  sensors: {type: force}
