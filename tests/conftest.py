"""Shared fixtures: small robots built in code."""

from __future__ import annotations

import pytest

from wbc.testing import planar_arm, spatial_arm


@pytest.fixture(scope="session")
def arm6():
    return spatial_arm()


@pytest.fixture(scope="session")
def planar2():
    return planar_arm(2)
