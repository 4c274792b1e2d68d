"""Small pinocchio robots for the plant tests (a free-flying ball, a Cartesian XYZ robot)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def free_ball(mass: float = 1.0, radius: float = 0.05) -> pin.Model:
    """A free-flyer body of ``mass`` [kg] (solid sphere inertia), frame 'ball' at its centre."""
    model = pin.Model()
    model.name = "free_ball"
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(j, pin.Inertia.FromSphere(mass, radius), pin.SE3.Identity())
    model.addFrame(pin.Frame("ball", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model


def xyz_robot(mass: float = 1.0) -> pin.Model:
    """Three prismatic joints x, y, z carrying a point-like body of ``mass`` [kg], frame 'tip'.

    Intermediate carriages are massless, so the joint-space inertia is mass·I and the joint
    torques are Cartesian forces [N] on the tip.
    """
    model = pin.Model()
    model.name = "xyz"
    parent = 0
    eps = pin.Inertia(1e-9, np.zeros(3), 1e-12 * np.eye(3))
    for axis, name in (
        (pin.JointModelPX(), "x"),
        (pin.JointModelPY(), "y"),
        (pin.JointModelPZ(), "z"),
    ):
        parent = model.addJoint(parent, axis, pin.SE3.Identity(), name)
        if name != "z":
            model.appendBodyToJoint(parent, eps, pin.SE3.Identity())
    model.appendBodyToJoint(parent, pin.Inertia.FromSphere(mass, 0.02), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model
