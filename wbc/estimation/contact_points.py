"""Contact-point estimation for the controller (paper §4.2).

On the PUMA the link-3 contact slides across the link while joint 4 moves, so its point on the
link and its normal must be re-estimated every servo tick "using the geometry of the environment
and the fact that the environment was stationary". :class:`CapsulePlaneEstimator` does this from
the CONTROLLER's kinematics (the link pose it computes) and its knowledge of the surface: the
point of the link's capsule closest to the plane, with the plane normal as contact normal.

For a link nearly parallel to the plane the closest point is ill-defined (a line contact); the
estimator uses the plant's own smoothed rule (:func:`wbc.geometry.line_contact`):
the middle of the axis when parallel, the closest end when tilted by more than a few ``band``
over the capsule length, continuously in between. On a bounded plane (a strip or board with
edges) only the part of the link over the patch counts, which localises the contact. With the
same band and an exact model the estimate is the plant's contact point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.errors import ConfigError, InvalidState
from wbc.geometry import Capsule, PlaneLike, Sphere, capsule_plane, sphere_plane

__all__ = ["CapsulePlaneEstimator", "ContactEstimate", "SpherePlaneEstimator"]


@dataclass(frozen=True, eq=False)
class ContactEstimate:
    """Estimated contact of a link with a surface.

    Attributes:
        point_world: contact point on the link surface [m], world, shape (3,).
        point_frame: the same point in the capsule's frame coordinates [m], shape (3,) (what
            :meth:`wbc.contacts.Contact.update` takes as ``point``).
        normal: contact normal, world, out of the environment toward the robot, shape (3,).
        distance: effective gap between link and plane [m] (negative = penetration).
        s: parameter of the point on the capsule axis, 0 at ``p0``, 1 at ``p1``.
    """

    point_world: NDArray[np.float64]
    point_frame: NDArray[np.float64]
    normal: NDArray[np.float64]
    distance: float
    s: float


class CapsulePlaneEstimator:
    """Closest point of a link capsule to a known plane, from the controller's link pose.

    Args:
        capsule: the link's capsule (frame coordinates), as the controller knows it.
        plane: the environment plane, as the controller knows it.
        band: smoothing ε [m] of the near-parallel case (≥ 0), as the plant's
            ``line_contact_band``; 0 picks the closest end (the middle when exactly parallel).
    """

    def __init__(self, capsule: Capsule, plane: PlaneLike, band: float = 5.0e-4) -> None:
        if not band >= 0.0:
            raise ConfigError(f"estimator band must be ≥ 0 [m], got {band}", field="band")
        self.capsule = capsule
        self.plane = plane
        self.band = float(band)

    def estimate(self, T_world_frame: pin.SE3 | NDArray[np.float64]) -> ContactEstimate:
        """Estimate the contact from the pose of the capsule's frame.

        Args:
            T_world_frame: pose of ``capsule.frame`` in world (pin.SE3 or 4×4 matrix), from the
                controller's kinematics.
        """
        T = T_world_frame.homogeneous if hasattr(T_world_frame, "homogeneous") else T_world_frame
        T = np.asarray(T, dtype=np.float64)
        R, o = T[:3, :3], T[:3, 3]
        cap, plane = self.capsule, self.plane
        a = R @ cap.p0 + o
        b = R @ cap.p1 + o
        d, n, p, s = capsule_plane(a, b, cap.radius, plane, self.band)
        if not np.isfinite(d):
            raise InvalidState(
                f"link capsule '{cap.name}' does not project onto the bounded surface "
                f"'{plane.name}': no contact point to estimate"
            )
        p_frame = R.T @ (p - o)
        return ContactEstimate(p, p_frame, n.copy(), d, s)

    def estimate_from_kinematics(self, kin: Any, frame_id: int) -> ContactEstimate:
        """Estimate from a :class:`wbc.model.Kinematics` snapshot (uses ``kin.placement``)."""
        return self.estimate(kin.placement(frame_id))


class SpherePlaneEstimator:
    """Contact point of a spherical tip on a known plane, from the controller's frame pose.

    The point is the sphere's point deepest toward the plane, centre − r n; as the tool turns,
    it moves over the sphere (paper §4.2: "within a couple of millimeters" on the PUMA).

    Args:
        sphere: the tip sphere (frame coordinates), as the controller knows it.
        plane: the environment plane, as the controller knows it.
    """

    def __init__(self, sphere: Sphere, plane: PlaneLike) -> None:
        self.sphere = sphere
        self.plane = plane

    def estimate(self, T_world_frame: pin.SE3 | NDArray[np.float64]) -> ContactEstimate:
        """Estimate the contact from the pose of the sphere's frame (pin.SE3 or 4×4)."""
        T = T_world_frame.homogeneous if hasattr(T_world_frame, "homogeneous") else T_world_frame
        T = np.asarray(T, dtype=np.float64)
        R, o = T[:3, :3], T[:3, 3]
        c = R @ self.sphere.center + o
        d, n, p = sphere_plane(c, self.sphere.radius, self.plane)
        return ContactEstimate(p, R.T @ (p - o), n.copy(), d, 0.0)

    def estimate_from_kinematics(self, kin: Any, frame_id: int) -> ContactEstimate:
        """Estimate from a :class:`wbc.model.Kinematics` snapshot (uses ``kin.placement``)."""
        return self.estimate(kin.placement(frame_id))
