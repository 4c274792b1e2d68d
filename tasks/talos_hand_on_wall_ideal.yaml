# The ideal variant: the plant is what the controller believes (wall as stiff as k̂_s, no
# damping or friction on the wall, no mass error, no noise); the floor under the supports keeps
# its compliance and friction. Each force step then follows its designed response.
schema_version: 1
extends: talos_hand_on_wall
name: talos_hand_on_wall_ideal
description: >-
  TALOS hand on wall with an ideal plant: the hand force's square wave decoupled from the CoM
  sway, torso and posture.
plant:
  ideal: true
