"""Controller-side contact estimation: what the controller infers about its contacts per tick.

- :mod:`wbc.estimation.contact_points`: the contact point and normal of a link capsule or a tool
  sphere on a known plane, from the controller's frame pose (paper §4.2);
- :mod:`wbc.estimation.trackers`: the signed gap of each contact's robot geometry to its surface,
  and the moving point of a sliding contact, from the controller's kinematics.

Both use the plane rules of :mod:`wbc.geometry`, as the plant does; neither imports the plant.
"""

from wbc.estimation.contact_points import (
    CapsulePlaneEstimator,
    ContactEstimate,
    SpherePlaneEstimator,
)
from wbc.estimation.trackers import CapsuleTracker, ContactTracker, SphereTracker, make_tracker

__all__ = [
    "CapsulePlaneEstimator",
    "CapsuleTracker",
    "ContactEstimate",
    "ContactTracker",
    "SpherePlaneEstimator",
    "SphereTracker",
    "make_tracker",
]
