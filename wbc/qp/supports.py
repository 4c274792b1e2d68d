"""Rigid supports in the QP's decision vector: the contact-wrench cone on a wrench block.

The support itself (rows, pose feedback, cone in its own axes) is :class:`wbc.supports.Support`;
this module writes its cone on the block ``force:<name>`` of a :class:`~wbc.qp.layout.Layout`.
"""

from __future__ import annotations

from wbc.model import Kinematics
from wbc.qp.layout import Layout
from wbc.qp.terms import Inequality
from wbc.supports import Support

__all__ = ["Support", "support_inequalities"]


def support_inequalities(
    support: Support, kin: Kinematics, frame_id: int, layout: Layout
) -> Inequality:
    """The support's contact-wrench cone (world axes) on its wrench block of ``layout``."""
    _, lower, upper, names = support.local_rows()
    C = layout.embed(f"force:{support.name}", support.world_rows(kin, frame_id))
    return Inequality.trusted(C, lower, upper, names)
