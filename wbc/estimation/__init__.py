"""Controller-side contact estimation: what the controller infers about its contacts per tick.

:mod:`wbc.estimation.trackers`: the signed gap of each contact's robot geometry to its surface,
and the moving point of a sliding contact, from the controller's kinematics.
"""

from wbc.estimation.trackers import CapsuleTracker, ContactTracker, SphereTracker, make_tracker

__all__ = ["CapsuleTracker", "ContactTracker", "SphereTracker", "make_tracker"]
