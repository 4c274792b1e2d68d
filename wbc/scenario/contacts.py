"""Contacts and their channels: the contact rows, force controllers, references and trackers."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc import signals
from wbc.config import FORCE_DESIGNS, ContactSpec, LoadedScenario
from wbc.contacts import Contact, ContactType
from wbc.errors import ConfigError, FrameNotFound
from wbc.estimation.contact_points import CapsulePlaneEstimator, SpherePlaneEstimator
from wbc.estimation.trackers import ContactTracker, make_tracker
from wbc.force_control import DeflectionFusion, ForceController, FusionDesign, make_force_controller
from wbc.geometry import Capsule, Sphere
from wbc.model import Kinematics, RobotModel
from wbc.plant import Plane
from wbc.problem import order_contacts, stack_contacts
from wbc.scenario.signals import build_signal
from wbc.scenario.world import contact_geometry, surface_plane

__all__ = ["ContactChannel", "build_contacts", "design_of"]

Array = NDArray[np.float64]


@dataclass
class ContactChannel:
    """A controlled contact with everything the loop needs per tick.

    Attributes:
        contact: the controller's contact (rows nᵀJ).
        force_controller: the channel's force controller (f* from measured and desired force).
        reference: desired force f_d(t) [N].
        tracker: the contact geometry from a kinematics snapshot: returns the signed gap [m]
            (negative pressing in) and, when ``slides``, re-estimates the contact point
            (:mod:`wbc.estimation.trackers`); None without a contact geometry.
        slides: whether the tracker moves the contact point (``estimate_point``).
        fusion: fuses the force reading with the contact model (deflection, and the friction of
            the mates) before the force controller, or None (the raw reading).
        mates: indices (in the channel list) of the other contacts whose forces the same sensor
            carries: their friction enters this channel's reading.

    """

    contact: Contact
    force_controller: ForceController
    reference: signals.Signal
    tracker: ContactTracker | None = None
    slides: bool = False
    fusion: DeflectionFusion | None = None
    mates: tuple[int, ...] = ()


def _auto_point(
    robot: RobotModel,
    kin: Kinematics,
    frame_id: int,
    geometry: Sphere | Capsule | None,
    plane: Plane,
) -> Array:
    """Contact point in frame coordinates: the geometry's point closest to the plane."""
    R, o = kin.frame_pose(frame_id)
    if geometry is None:
        return np.zeros(3)
    Rg, og = kin.frame_pose(robot.frame_id(geometry.frame))
    T_world_geometry = np.eye(4)
    T_world_geometry[:3, :3], T_world_geometry[:3, 3] = Rg, og
    estimator = (
        SpherePlaneEstimator(geometry, plane)
        if isinstance(geometry, Sphere)
        else CapsulePlaneEstimator(geometry, plane)
    )
    p_world = estimator.estimate(T_world_geometry).point_world
    return R.T @ (p_world - o)


def build_contacts(loaded: LoadedScenario, robot: RobotModel, q0: Array) -> list[ContactChannel]:
    """Contacts, force controllers and references, in priority order."""
    spec = loaded.spec
    T = 1.0 / spec.control_rate
    kin = robot.kinematics(q0, np.zeros(robot.nv))
    channels = []
    for i, c in enumerate(spec.contacts):
        field = f"contacts.{i}"
        plane = surface_plane(spec, c.surface)
        try:
            frame_id = robot.frame_id(c.frame)
        except FrameNotFound as exc:
            raise loaded.error(f"{field}.frame", str(exc)) from None
        geometry = None
        if c.geometry is not None:
            try:
                geometry = contact_geometry(robot, c.geometry)
            except ConfigError as exc:
                raise loaded.error(f"{field}.geometry", exc.reason) from None
        normal = np.asarray(c.normal if c.normal is not None else plane.normal, dtype=float)
        point = (
            _auto_point(robot, kin, frame_id, geometry, plane)
            if c.point == "auto"
            else np.asarray(c.point)
        )
        try:
            contact = Contact(
                c.name,
                robot,
                c.frame,
                point,
                normal,
                c.stiffness,
                type=ContactType(c.type),
                priority=c.priority,
                moment_axes=c.moment_axes,
            )
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
        try:
            fc = make_force_controller(_force_design(c), T, c.stiffness)
        except ConfigError as exc:
            raise loaded.error(
                f"{field}.force_controller.{exc.field or 'type'}", exc.reason
            ) from None
        tracker = None
        for key, wanted in (("estimate_point", c.estimate_point), ("fusion", c.fusion)):
            if wanted and geometry is None:
                raise loaded.error(f"{field}.{key}", f"{key} needs the contact's 'geometry'")
        six_axis = spec.plant.sensors.type == "six_axis"  # the wrench estimator needs the gap
        if c.estimate_point or c.fusion is not None or (six_axis and geometry is not None):
            tracker = make_tracker(robot, contact, geometry, plane, c.estimate_point)
        channels.append(
            ContactChannel(contact, fc, build_signal(c.reference), tracker, c.estimate_point)
        )
    ordered = order_contacts([ch.contact for ch in channels])
    by_contact = {id(ch.contact): (ch, c) for ch, c in zip(channels, spec.contacts, strict=True)}
    result = [by_contact[id(c)][0] for c in ordered]
    specs = [by_contact[id(c)][1] for c in ordered]
    for ch, c in zip(result, specs, strict=True):  # fusion: which other contacts share its sensor
        if c.fusion is None:
            continue
        # a six-axis sensor's wrench is resolved per contact first: no mate's friction is left
        ch.mates = tuple(
            j
            for j, other in enumerate(specs)
            if other is not c
            and other.sensor == c.sensor
            and (c.sensor == "wrist" or other.surface == c.surface)
            and spec.plant.sensors.type != "six_axis"
        )
        try:
            design = design_of(FusionDesign, c.fusion)
        except ConfigError as exc:
            i = spec.contacts.index(c)
            raise loaded.error(f"contacts.{i}.fusion.{exc.field or 'type'}", exc.reason) from None
        ch.fusion = DeflectionFusion(design, T, c.stiffness, n_mates=len(ch.mates))
    _check_controllable(loaded, robot, kin, result)
    return result


def design_of(design_cls: type, spec: Any) -> Any:
    """The design dataclass ``design_cls`` filled from its YAML mirror ``spec``."""
    return design_cls(**{f.name: getattr(spec, f.name) for f in dataclasses.fields(design_cls)})


def _force_design(c: ContactSpec) -> Any:
    """The force-controller design dataclass of a contact spec (registry keyed by ``type``)."""
    return design_of(FORCE_DESIGNS[c.force_controller.type], c.force_controller)  # type: ignore[attr-defined]


def _check_controllable(
    loaded: LoadedScenario, robot: RobotModel, kin: Kinematics, channels: list[ContactChannel]
) -> None:
    """Every contact row must be producible by the joints and independent of the rows before."""
    contacts = [ch.contact for ch in channels]
    if not contacts:
        return
    space = stack_contacts(contacts, kin)
    index = {c.name: i for i, c in enumerate(loaded.spec.contacts)}
    A_inv = np.linalg.inv(kin.A)
    row = 0
    kept: list[Array] = []
    for c in contacts:
        for k in range(c.n_rows):
            j = space.J[row]
            field = f"contacts.{index[c.name]}"
            if np.linalg.norm(j) < 1e-6:
                raise loaded.error(
                    field,
                    f"contact '{c.name}' on frame '{c.frame}' cannot produce a force along its "
                    f"{'normal' if k == 0 else 'moment axis'} {np.round(c.normal, 3).tolist()}: "
                    "the joints that move this link cannot move the point along that direction "
                    f"at the initial pose (row nᵀJ = {np.round(j, 6).tolist()})",
                )
            basis = np.array([*kept, j])
            Li = basis @ A_inv @ basis.T
            if np.linalg.eigvalsh(Li).min() < 1e-10 * max(1.0, np.trace(Li)):
                raise loaded.error(
                    field,
                    f"contact '{c.name}' row {k} is not independent of the higher-priority rows at "
                    "the initial pose: the joints cannot control these forces separately",
                )
            kept.append(j)
            row += 1
