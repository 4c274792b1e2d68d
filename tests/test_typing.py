"""What the type checker found: a bad fault spec raised TypeError instead of a ConfigError.

``mypy`` runs in ``make lint`` (configuration in pyproject.toml); this file keeps the behaviour
its first run corrected.
"""

from __future__ import annotations

import pytest

from wbc.errors import ConfigError
from wbc.plant.faults import SurfaceMoved


def test_a_surface_move_that_is_not_a_3_vector_names_the_field():
    with pytest.raises(ConfigError, match=r"must be a 3-vector \[m\], got \(0.0, 0.0\)") as exc:
        SurfaceMoved(surface="table", time=1.0, displacement=(0.0, 0.0))  # type: ignore[arg-type]
    assert exc.value.field == "displacement"
