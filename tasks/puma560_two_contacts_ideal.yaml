# The ideal variant: the plant is exactly what the controller believes (no stiffness or mass
# error, no friction, no noise), so the decoupling the theory promises shows: each force follows
# its designed 0.23 s response and the other channel does not move.
schema_version: 1
extends: puma560_two_contacts
name: puma560_two_contacts_ideal
description: >-
  Two contacts on the end-effector with an ideal plant (plant = controller model): pure
  decoupling of the two force channels and of the wrist motion.
# the plant is the controller's model: nothing to tell apart, so the wrist sensor stays the
# force sum of the earlier results and nothing is fed forward
controller: {friction_compensation: false}
plant:
  ideal: true
  sensors: {type: force}
