"""Shared fixtures: the project's FMUs (built once per test session if missing) and FMUs packed
from Python sources by pythonfmu3 (load those through ``helpers.in_child_process``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# the calls of every AOT kernel checked against its signature (the first 200 of each), here and in every
# process the tests start
# (an AOT function checks nothing itself: biobot_cosim/compiled.py)
os.environ.setdefault("BIOBOT_COSIM_AOT_CHECK", "1")

from biobot_cosim.fmi import build as fmu_build


@pytest.fixture(scope="session")
def land_fmus():
    """{2: path, 3: path} of the LandCardiomyocyte FMUs."""
    paths = {v: fmu_build.fmu_path("LandCardiomyocyte", v) for v in fmu_build.FMI_VERSIONS}
    if not all(p.exists() for p in paths.values()) or not fmu_build.fmu_path("HillTwitch", 2).exists():
        fmu_build.build()
    return paths


FMU_SOURCES = Path(__file__).parent / "fmu_sources"


@pytest.fixture(scope="session")
def python_fmu_builder(tmp_path_factory):
    """A function: name of a Python cell model in tests/fmu_sources -> the .fmu pythonfmu3 packs of it."""

    def build(name: str) -> Path:
        out = tmp_path_factory.mktemp(name)
        subprocess.run(
            [sys.executable, "-m", "pythonfmu3", "build", "-f", str(FMU_SOURCES / f"{name}.py"), "-d", str(out)],
            check=True,
            capture_output=True,
        )
        return out / f"{name}.fmu"

    return build


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of two process workers on 127.0.0.1, stopped after the module."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()
