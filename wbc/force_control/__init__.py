"""Per-contact force controllers on the decoupled plant f̈ = k_s f* (docs/design.md §10).

Three controllers share one interface (:class:`ForceController`): the PI baseline with velocity
damping, full-state feedback with a reference model, and the Active Observer. Build one from its
frozen design with :func:`make_force_controller`::

    ctrl = make_force_controller(AOBDesign(), T=0.002, k_s=6000.0)
    f_star = ctrl.update(f_measured, f_desired, velocity)

What a controller is given as ``f_measured`` may be the raw reading or the reading fused with the
contact deflection (:class:`DeflectionFusion`, :mod:`wbc.force_control.fusion`). A reading that
cannot be a contact force (NaN, beyond the sensor range, frozen, outside the AOB's innovation
gate) is refused by the channel (:class:`ReadingGuardDesign`) and treated as a dropout; a lost
contact is detected from the reading and from the kinematics (:class:`ContactLossDesign`).
"""

from __future__ import annotations

from collections.abc import Callable

from wbc.errors import ConfigError
from wbc.force_control.aob import AOBController, AOBDesign, KalmanGain, NoiseSource, Prediction
from wbc.force_control.base import (
    ContactLossDesign,
    ForceController,
    ForceControllerStatus,
    LossCause,
    ReadingGuard,
    ReadingGuardDesign,
)
from wbc.force_control.fusion import DeflectionFusion, FusionDesign
from wbc.force_control.noise import WindowedVariance
from wbc.force_control.pi import PIController, PIDesign
from wbc.force_control.state_feedback import StateFeedbackController, StateFeedbackDesign

__all__ = [
    "DESIGN_TYPES",
    "FORCE_CONTROLLERS",
    "AOBController",
    "AOBDesign",
    "ContactLossDesign",
    "DeflectionFusion",
    "ForceController",
    "ForceControllerDesign",
    "ForceControllerStatus",
    "FusionDesign",
    "KalmanGain",
    "LossCause",
    "NoiseSource",
    "PIController",
    "PIDesign",
    "Prediction",
    "ReadingGuard",
    "ReadingGuardDesign",
    "StateFeedbackController",
    "StateFeedbackDesign",
    "WindowedVariance",
    "design_type",
    "make_force_controller",
]

ForceControllerDesign = PIDesign | StateFeedbackDesign | AOBDesign

#: registry: design type → (YAML type name, constructor(design, T, k_s))
FORCE_CONTROLLERS: dict[type, tuple[str, Callable[..., ForceController]]] = {
    PIDesign: ("pi", PIController),
    StateFeedbackDesign: ("state_feedback", StateFeedbackController),
    AOBDesign: ("aob", AOBController),
}


#: YAML ``type`` name → design dataclass (the inverse of FORCE_CONTROLLERS' names)
DESIGN_TYPES: dict[str, type] = {name: t for t, (name, _) in FORCE_CONTROLLERS.items()}


def design_type(name: str) -> type:
    """Return the design dataclass for a YAML ``type`` name; ConfigError lists the known names."""
    try:
        return DESIGN_TYPES[name]
    except (KeyError, TypeError):
        allowed = ", ".join(map(repr, DESIGN_TYPES))
        raise ConfigError(
            f"unknown force controller type {name!r}; allowed: {allowed}", field="type"
        ) from None


def make_force_controller(design: ForceControllerDesign, T: float, k_s: float) -> ForceController:
    """Build the controller for ``design`` with servo period ``T`` [s] and model stiffness ``k_s``.

    ``k_s`` is the controller's model k̂_s [N/m] of the contact stiffness. Raises ConfigError for
    an unknown design type, listing the registered ones.
    """
    entry = FORCE_CONTROLLERS.get(type(design))
    if entry is None:
        allowed = ", ".join(
            f"{t.__name__} ({name!r})" for t, (name, _) in FORCE_CONTROLLERS.items()
        )
        raise ConfigError(
            f"unknown force controller design {type(design).__name__}; allowed: {allowed}",
            field="design",
        )
    return entry[1](design, T, k_s)
