# The stiffness question on a humanoid: TALOS stands on both feet and presses its right hand on a
# wall (the hand's normal force at the top priority, the centre of mass, torso and posture below
# it). How stiff may the real wall be against the controller's k̂_s = 10 000 N/m before the hand's
# force steps stop settling in time, and does the AOB hold where the PI does not? The first two
# steps of the scenario (−20 → −60 → −20 N), the wall 1 to 5 times as stiff as the model, the
# paper's sensor noise, two seeds per point.
schema_version: 1
name: talos_wall_stiffness
description: >-
  TALOS hand on wall: AOB vs PI over a wall 1-5x as stiff as the controller's model (the
  realistic variant's plant, 2 seeds each): settling of the hand's force steps, no fall.
scenario: talos_hand_on_wall
overrides:
  duration: 4.0                   # [s] the steps at 1.0 s and 2.5 s
parameters:
  - name: stiffness_ratio         # k_s / k̂_s of every plant surface (the floor's corners too)
    field: plant.stiffness_scale
    values: [1.0, 2.0, 3.0, 5.0]
  - name: controller              # the same design settling time t_s = 0.3 s
    field: contacts.*.force_controller
    values:
      AOB: {type: aob, t_s: 0.3, K_v: 100.0, q: [0.0, 0.0, 0.03]}
      PI: {type: pi, t_s: 0.3}
seeds: {first: 1, count: 2}
metrics:
  - settling_time_max_s
  - overshoot_max_percent
  - rms_error_N
  - contact_lost_ticks
success:                          # every step of the hand's force
  settling_time_max_s: 0.45       # [s] 1.5x the designed 0.3 s
plots: {x: stiffness_ratio, y: controller}
