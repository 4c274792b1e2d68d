# The paper's question (§3, Fig. 5) on the whole robot: how far may the real contact stiffness be
# from the controller's k̂_s before each force controller stops meeting its targets? The PUMA560
# two-contact scenario (10 N steps on the table and on the board, one at a time), with the plant's
# surfaces 0.25 to 5 times as stiff as k̂_s = 6000 N/m, three levels of force-sensor noise and
# three force controllers designed for the same 0.23 s settling time. Three seeds per point.
schema_version: 1
name: stiffness_mismatch
description: >-
  AOB vs PI vs state feedback on the PUMA560 two-contact scenario over 0.25-5x plant stiffness
  and three sensor-noise levels (3 seeds each).
scenario: puma560_two_contacts
overrides:
  duration: 5.0                   # [s] the four force steps (1-4 s); the sliding motion is later
parameters:
  - name: stiffness_ratio         # k_s / k̂_s: every surface of the plant, against the model's
    field: plant.stiffness_scale
    values: [0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
  - name: noise                   # force-sensor noise [N²], at rest and while sliding
    field: plant.noise
    values:
      none: {variance: 0.0, sliding_variance: 0.0}
      paper: {variance: 0.6, sliding_variance: 100.0, sliding_speed: 0.02}
      4x paper: {variance: 2.4, sliding_variance: 400.0, sliding_speed: 0.02}
  - name: controller              # the same design settling time t_s = 0.23 s on every contact
    field: contacts.*.force_controller
    values:
      AOB: {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}
      PI: {type: pi, t_s: 0.23}   # triple-pole design: K_v ≈ 103, K_p ≈ 3530, K_i ≈ 40400
      state feedback: {type: state_feedback, t_s: 0.23, K_v: 100.0}
seeds: {first: 1, count: 3}
metrics:
  - settling_time_max_s
  - overshoot_max_percent
  - peak_coupling_percent_of_step
  - rms_error_N
  - contact_lost_ticks
success:                          # on both contacts, every step
  settling_time_max_s: 0.5        # [s] (the design's 0.23 s, plus the noise-driven jitter)
  peak_coupling_percent_of_step: 20.0
plots: {x: stiffness_ratio, y: noise, by: controller}
