# Ideal variant: plant = controller model on the table; the floor keeps its compliance and
# friction under the supports.
schema_version: 1
extends: g1_hands_on_table
name: g1_hands_on_table_ideal
description: >-
  G1 hands on table with an ideal plant: each hand's force decoupled from the other's and from
  the CoM shift.
plant:
  ideal: true
