"""What the type checker found: a bad fault spec, an unhashable support record of the log.

``mypy`` runs in ``make lint`` (configuration in pyproject.toml); this file keeps the behaviour
its runs corrected: a fault spec raised TypeError instead of a ConfigError (the first run), a
frozen support record held its corner names in a set (the second).
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from wbc import robots
from wbc.errors import ConfigError
from wbc.plant.faults import SurfaceMoved
from wbc.simulation import plant_supports


def test_a_surface_move_that_is_not_a_3_vector_names_the_field():
    with pytest.raises(ConfigError, match=r"must be a 3-vector \[m\], got \(0.0, 0.0\)") as exc:
        SurfaceMoved(surface="table", time=1.0, displacement=(0.0, 0.0))  # type: ignore[arg-type]
    assert exc.value.field == "displacement"


def test_a_logged_support_holds_its_corners_frozen_and_is_hashable():
    """The second run: a frozen support record held its corner names in a (mutable) set."""
    robot = robots.load("g1")
    plant = SimpleNamespace(pairs=[("left_foot_0", "floor"), ("right_foot_3", "floor")])
    supports = plant_supports(robot, plant)
    assert [s.name for s in supports] == ["left_foot", "right_foot"]
    assert supports[0].geometries == frozenset(f"left_foot_{i}" for i in range(4))
    assert len(set(supports)) == 2  # hashing a frozen dataclass hashes its fields
