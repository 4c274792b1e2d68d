"""Shared fixtures: small robots built in code, and the benchmark scripts as modules."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from wbc.testing import planar_arm, spatial_arm


@pytest.fixture(scope="session")
def arm6():
    return spatial_arm()


@pytest.fixture(scope="session")
def planar2():
    return planar_arm(2)


@pytest.fixture(scope="session")
def benchmark_script():
    """Load ``benchmarks/<name>.py`` as a module (the scripts are not a package)."""

    def load(name: str):
        path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None
        assert spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
