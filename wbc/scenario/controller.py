"""The whole-body controller from the spec, through a registry keyed by ``controller.type``."""

from __future__ import annotations

from collections.abc import Callable

from wbc.config import ControllerSpec, LoadedScenario, RankSpec
from wbc.controllers import AnalyticController, WholeBodyController
from wbc.errors import ConfigError
from wbc.model import RobotModel
from wbc.rank import RankPolicy, RankSettings
from wbc.scenario.supports import build_supports
from wbc.supports import Support

__all__ = ["CONTROLLERS", "build_controller"]


def _rank(spec: RankSpec) -> RankSettings:
    return RankSettings(
        policy=RankPolicy.parse(spec.policy),
        tolerance=spec.tolerance,
        threshold=spec.threshold,
        damping_max=spec.damping_max,
    )


def build_controller(
    loaded: LoadedScenario,
    robot: RobotModel,
    kind: str | None = None,
    supports: list[Support] | None = None,
) -> WholeBodyController:
    """The whole-body controller named by the spec (or ``kind``, e.g. from ``--controller``).

    ``supports`` (default: built from the spec) are the floating base's rigid supports.
    """
    c = loaded.spec.controller
    kind = kind or c.type
    builder = CONTROLLERS.get(kind)
    if builder is None:
        raise loaded.error(
            "controller.type", f"unknown controller {kind!r}; allowed: {', '.join(CONTROLLERS)}"
        )
    if supports is None:
        supports = build_supports(loaded, robot)
    try:
        return builder(c, robot, supports)
    except ConfigError as exc:
        raise loaded.error(f"controller.{exc.field or 'type'}", exc.reason) from None


def _hqp(c: ControllerSpec, robot: RobotModel, supports: list[Support]) -> WholeBodyController:
    from wbc.qp import HierarchicalQPController  # imported lazily: only the QP path needs it

    return HierarchicalQPController(
        robot,
        contact_rank=_rank(c.contact_rank),
        motion_rank=_rank(c.motion_rank),
        backend=c.qp_backend,
        torque_limits=c.torque_limits,
        joint_limit_horizon=c.joint_limit_horizon,
        supports=supports,
    )


#: ``controller.type`` → the controller of its spec
CONTROLLERS: dict[
    str, Callable[[ControllerSpec, RobotModel, list[Support]], WholeBodyController]
] = {
    "analytic": lambda c, robot, supports: AnalyticController(
        robot,
        contact_rank=_rank(c.contact_rank),
        motion_rank=_rank(c.motion_rank),
        supports=supports,
    ),
    "hqp": _hqp,
}
