"""Robot-model layer over pinocchio, in three modules.

- :mod:`wbc.model.robot` — :class:`RobotModel` (a pinocchio model with what a controller needs:
  actuated joints, torque limits, frames, named poses) and :class:`RobotInfo`;
- :mod:`wbc.model.kinematics` — :class:`Kinematics`, the read-only snapshot of one tick;
- :mod:`wbc.model.spatial` — frames and points fixed on them as plain floats
  (:class:`FrameKinematics`, :class:`PointKinematics`, :func:`point_state`, :func:`point_rows`).
"""

from wbc.model.kinematics import Q_MAX, V_MAX, Kinematics
from wbc.model.robot import RobotInfo, RobotModel
from wbc.model.spatial import (
    FrameKinematics,
    FrameState,
    FrameTerms,
    PointKinematics,
    PointTerms,
    cross,
    point_rows,
    point_state,
)

__all__ = [
    "Q_MAX",
    "V_MAX",
    "FrameKinematics",
    "FrameState",
    "FrameTerms",
    "Kinematics",
    "PointKinematics",
    "PointTerms",
    "RobotInfo",
    "RobotModel",
    "cross",
    "point_rows",
    "point_state",
]
