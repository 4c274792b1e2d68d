# Ideal variant: plant = controller model on the table and the wall; the floor keeps its
# compliance and friction under the supports.
schema_version: 1
extends: talos_forearm_and_hand
name: talos_forearm_and_hand_ideal
description: >-
  TALOS forearm on table and hand on wall with an ideal plant: the two force channels decoupled
  from each other and from the CoM motion.
plant:
  ideal: true
