# The ideal variant of the static three-contact experiment: plant = controller model.
schema_version: 1
extends: puma560_three_contacts_static
name: puma560_three_contacts_static_ideal
description: >-
  Three contacts over two links, static, with an ideal plant: the square wave on one contact
  leaves the two others untouched.
plant:
  ideal: true
