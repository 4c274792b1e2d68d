"""Per-tick contact trackers: the signed gap of a contact, and its sliding point, from kinematics.

A tracker reads the controller's own kinematics snapshot and its knowledge of the surface (the
scenario's plane), never the plant. Called once per tick, it returns the signed gap [m] between
the robot geometry and the plane (negative when the geometry presses into the surface) and, for
a contact that slides (``estimate_point``), moves the contact's point to the geometry's point
closest to the plane (paper §4.2: the point is re-estimated every servo tick "using the geometry
of the environment and the fact that the environment was stationary").

- a sphere touches at centre − r n;
- a capsule follows the plant's smoothed line-contact rule
  (:func:`wbc.geometry.line_contact`, band ε of
  :class:`wbc.estimation.contact_points.CapsulePlaneEstimator`), so an exact model gives the plant's
  point and gap.

The plane is taken as unbounded (a contact is tracked while it lasts; the patch edges matter to
the plant, which decides whether there is a contact at all). The arithmetic is on Python floats
from the snapshot's frame states: a handful of 3-vectors per tick, where numpy's per-call cost
would dominate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from wbc.contacts import Contact
from wbc.estimation.contact_points import CapsulePlaneEstimator
from wbc.geometry import Capsule, PlaneLike, Sphere, line_contact, plane_gap
from wbc.model import FrameState, Kinematics, RobotModel

__all__ = ["CapsuleTracker", "ContactTracker", "SphereTracker", "make_tracker"]


class ContactTracker(ABC):
    """The gap of one contact's robot geometry to its plane, and (``slide``) its moving point.

    Args:
        robot: the controller's model (resolves the geometry's frame).
        contact: the controlled contact; with ``slide`` its point is moved every call
            (:meth:`wbc.contacts.Contact.slide`).
        plane: the surface as the controller knows it (point [m] and unit normal, world).
        geometry_frame: the frame the geometry is given in.
        slide: whether to re-estimate the contact point.

    Call it with a :class:`wbc.model.Kinematics` snapshot; it returns the signed gap [m].
    """

    __slots__ = ("_contact", "_fid", "_g_fid", "_n", "_n_point", "slide")

    def __init__(
        self,
        robot: RobotModel,
        contact: Contact,
        plane: PlaneLike,
        geometry_frame: str,
        slide: bool,
    ) -> None:
        self._contact = contact
        self._fid = contact.frame_id
        self._g_fid = robot.frame_id(geometry_frame)
        self._n = [float(x) for x in plane.normal]
        self._n_point = float(np.dot(plane.normal, plane.point))
        self.slide = bool(slide)

    @abstractmethod
    def __call__(self, kin: Kinematics) -> float:
        """Signed gap [m] at this snapshot (negative pressing in); moves a sliding point."""

    def _slide_to(self, kin: Kinematics, p_world: list[float]) -> None:
        """Move the contact's point to the world point ``p_world`` [m]."""
        self._contact.slide(_to_frame(kin.frame_state(self._fid), p_world))  # type: ignore[arg-type]


def _position(fr: FrameState, p: list[float]) -> list[float]:
    """World position [m] of the point ``p`` given in the coordinates of the frame ``fr``."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = fr[0]
    o0, o1, o2 = fr[1]
    x, y, z = p
    return [
        (r00 * x + r01 * y + r02 * z) + o0,
        (r10 * x + r11 * y + r12 * z) + o1,
        (r20 * x + r21 * y + r22 * z) + o2,
    ]


def _to_frame(fr: FrameState, x: list[float]) -> list[float]:
    """Coordinates in the frame ``fr`` of the world point ``x`` [m]: Rᵀ (x − o)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = fr[0]
    o = fr[1]
    d0, d1, d2 = x[0] - o[0], x[1] - o[1], x[2] - o[2]
    return [
        r00 * d0 + r10 * d1 + r20 * d2,
        r01 * d0 + r11 * d1 + r21 * d2,
        r02 * d0 + r12 * d1 + r22 * d2,
    ]


class SphereTracker(ContactTracker):
    """A spherical tip on a plane: the point centre − r n, the gap n · c − n · p₀ − r."""

    __slots__ = ("_center", "_radius")

    def __init__(
        self, robot: RobotModel, contact: Contact, sphere: Sphere, plane: PlaneLike, slide: bool
    ) -> None:
        super().__init__(robot, contact, plane, sphere.frame, slide)
        self._center = [float(x) for x in sphere.center]
        self._radius = float(sphere.radius)

    def __call__(self, kin: Kinematics) -> float:
        """Signed gap [m] of the sphere (negative pressing in); moves a sliding point."""
        c = _position(kin.frame_state(self._g_fid), self._center)
        n, r = self._n, self._radius
        if self.slide:
            self._slide_to(kin, [c[0] - r * n[0], c[1] - r * n[1], c[2] - r * n[2]])
        return plane_gap(n[0], n[1], n[2], self._n_point, c[0], c[1], c[2], r)


class CapsuleTracker(ContactTracker):
    """A link capsule on a plane, by the plant's smoothed line-contact rule."""

    __slots__ = ("_band", "_p0", "_p1", "_radius")

    def __init__(
        self, robot: RobotModel, contact: Contact, capsule: Capsule, plane: PlaneLike, slide: bool
    ) -> None:
        super().__init__(robot, contact, plane, capsule.frame, slide)
        self._p0 = [float(x) for x in capsule.p0]
        self._p1 = [float(x) for x in capsule.p1]
        self._radius = float(capsule.radius)
        self._band = CapsulePlaneEstimator(capsule, plane).band

    def __call__(self, kin: Kinematics) -> float:
        """Effective signed gap [m] of the capsule (negative pressing in); moves a sliding point."""
        fr = kin.frame_state(self._g_fid)
        a, b = _position(fr, self._p0), _position(fr, self._p1)
        n, r, n_point = self._n, self._radius, self._n_point
        gap, s = line_contact(
            plane_gap(n[0], n[1], n[2], n_point, a[0], a[1], a[2], r),
            plane_gap(n[0], n[1], n[2], n_point, b[0], b[1], b[2], r),
            self._band,
        )
        if self.slide:
            self._slide_to(
                kin,
                [
                    a[0] + s * (b[0] - a[0]) - r * n[0],
                    a[1] + s * (b[1] - a[1]) - r * n[1],
                    a[2] + s * (b[2] - a[2]) - r * n[2],
                ],
            )
        return gap


def make_tracker(
    robot: RobotModel, contact: Contact, geometry: Sphere | Capsule, plane: PlaneLike, slide: bool
) -> ContactTracker:
    """The tracker of ``contact``'s robot geometry (a sphere or a capsule) on ``plane``."""
    if isinstance(geometry, Capsule):
        return CapsuleTracker(robot, contact, geometry, plane, slide)
    return SphereTracker(robot, contact, geometry, plane, slide)
