"""Shared fixtures: the project's FMUs, built once per test session if missing."""

from __future__ import annotations

import pytest

from biobot_cosim import fmu_build


@pytest.fixture(scope="session")
def land_fmus():
    """{2: path, 3: path} of the LandCardiomyocyte FMUs."""
    paths = {v: fmu_build.fmu_path("LandCardiomyocyte", v) for v in fmu_build.FMI_VERSIONS}
    if not all(p.exists() for p in paths.values()):
        fmu_build.build()
    return paths
