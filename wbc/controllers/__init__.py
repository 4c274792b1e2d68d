"""Whole-body controllers: the analytic Park–Khatib controller and the hierarchical QP."""

from wbc.controllers.analytic import AnalyticController
from wbc.controllers.base import ControlOutput, LevelStatus, WholeBodyController

__all__ = ["AnalyticController", "ControlOutput", "LevelStatus", "WholeBodyController"]
