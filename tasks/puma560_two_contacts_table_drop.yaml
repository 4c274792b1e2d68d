# A fault scenario: the two-contact experiment (puma560_two_contacts) with the table dropping
# 5 cm at t = 1.1 s, while the table tip presses with 15 N. The table channel must report the
# loss within 50 ms (its reading stays pressing: the wrist sensor also carries the board's
# friction), stop pushing, approach the table along -n at a bounded speed, and take up force
# control again on re-contact without hitting harder than 1.5x the commanded force.
schema_version: 1
extends: puma560_two_contacts
name: puma560_two_contacts_table_drop
description: >-
  Two contacts on the end-effector; the table drops 5 cm at 1.1 s (15 N commanded): contact
  loss within 50 ms, a bounded approach, re-contact at most 1.5x the commanded force.
duration: 4.2                     # [s] 2.5 s of approach at 2 cm/s, then force control again

# the loss detection is shown on the wrist sensor's mixed reading (3-axis force sum), as before
controller: {friction_compensation: false}
plant:
  sensors: {type: force}

faults:
  - type: surface_moved
    surface: table
    time: 1.1                     # [s]
    displacement: [0.0, 0.0, -0.05]   # [m], world: 5 cm down, away from the tool
