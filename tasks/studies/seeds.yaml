# How much of a realistic three-contact run is the luck of one noise draw? The static and the
# moving three-contact scenarios as written (surfaces 3x stiffer than the model, 3 % heavier
# links, stiction, the paper's sensor noise), over 50 plant seeds each: one seed is one draw of
# the sensor and actuation noise, which the stick-slip of the sliding contacts amplifies.
schema_version: 1
name: seeds
description: >-
  The realistic three-contact scenarios (static and moving) over 50 noise seeds each: how the
  settling and coupling of their force steps spread.
scenario: [puma560_three_contacts_static, puma560_three_contacts_moving]
seeds: {first: 1, count: 50}
metrics:
  - settling_time_max_s
  - overshoot_max_percent
  - peak_coupling_percent_of_step
  - rms_error_N
  - contact_lost_ticks
success:                          # every step of every contact in the run
  settling_time_max_s: 0.35       # [s] the design's 0.23 s with room for the coupling
  peak_coupling_percent_of_step: 10.0
plots: {x: seed, by: scenario}
