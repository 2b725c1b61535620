"""Compiled code: numba's is cached once per user and per content of its sources, not per checkout;
the kernels every step calls come from the AOT module built at set-up (``biobot-cosim compile``),
which gives the same numbers as numba's versions and is never used for changed sources."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim import compiled
from biobot_cosim.cosim import coupling
from biobot_cosim.cosim.kernels import AOT_MODULES
from biobot_cosim.mechanics import dense, force_laws
from biobot_cosim.paths import COMPILED_CACHE_DIR

RUN = """
import json, sys
from biobot_cosim import compiled
from biobot_cosim.cosim.coupling import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
with CoSimulation(load_checked("scenarios/paper/VS.toml", ["simulation.duration_s=%s"])) as cs:
    r = cs.run(keep_rows=False)
    q = [float(v) for v in cs.mech.q]
imported = sorted(m for m in ("numba", "scipy") if m in sys.modules)
print(json.dumps({"q": q, "aot": compiled.aot_functions(), "imported": imported}))
"""


def _run(duration_s: float, **env) -> dict:
    p = subprocess.run(
        [sys.executable, "-c", RUN % duration_s],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **env},
        cwd=Path(__file__).parents[1],
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_the_compiled_laws_are_cached_in_the_users_cache_by_content():
    assert compiled.LOCATOR_INSTALLED
    path = Path(force_laws.forward_law._cache._cache_path)
    assert COMPILED_CACHE_DIR in path.parents  # not a __pycache__ beside the checkout's sources
    # the folder is named after the content of the sources: another checkout of the same sources finds it
    assert path.name == f"mechanics-{compiled._folder_digest(Path(force_laws.__file__).parent)}"


def test_a_run_uses_the_aot_kernels_imports_neither_numba_nor_scipy_and_matches_numba():
    # make fmus built the AOT module: a run finds every kernel in it and never loads numba (0.7 s of
    # start-up) nor SciPy (BLAS, LAPACK: 0.18 s); numba's versions of the same sources give the same
    # state after 1 s of crawling (both are the same LLVM code of the same functions, without
    # fast-math: equal to rounding, 1e-12 of the metre-scale coordinates leaves room for a different
    # CPU target)
    aot = _run(1.0)
    assert {f"{m}.run_steps" for m in AOT_MODULES[:1]} <= set(aot["aot"])
    assert all(aot["aot"].values()), aot["aot"]
    assert aot["imported"] == []
    jit = _run(1.0, BIOBOT_COSIM_AOT="0")
    assert not any(jit["aot"].values()) and "numba" in jit["imported"]
    np.testing.assert_allclose(aot["q"], jit["q"], rtol=0, atol=1e-12)
    assert aot["q"] != [0.0] * len(aot["q"])


def test_a_kernel_whose_sources_changed_is_numbas_not_the_stale_aot_version(tmp_path):
    # a copy of the user's AOT module in a cache of its own, its manifest saying that the mechanics
    # were built from other sources: those kernels are numba's, the coupling's stay AOT
    built = compiled.aot_dir()
    if not (built / "manifest.json").exists():
        pytest.skip("no AOT module built (make fmus builds it)")
    cache = tmp_path / "cache"
    target = cache / "compiled" / built.name
    shutil.copytree(built, target)
    numba_cache = f"numba-{compiled._numba().__version__}"
    for module in (dense, coupling):  # numba's cached code of these sources (as make fmus left it)
        folder = f"{Path(module.__file__).parent.name}-{compiled._folder_digest(Path(module.__file__).parent)}"
        shutil.copytree(COMPILED_CACHE_DIR / numba_cache / folder, cache / "compiled" / numba_cache / folder)
    manifest = json.loads((target / "manifest.json").read_text())
    for name in manifest:
        if name.startswith("mechanics__"):
            manifest[name] = "0" * 16
    (target / "manifest.json").write_text(json.dumps(manifest))
    got = _run(0.01, BIOBOT_COSIM_CACHE_DIR=str(cache))
    assert not any(v for k, v in got["aot"].items() if ".mechanics." in k)
    assert "numba" in got["imported"]


def test_the_written_out_products_and_solve_match_numpy():
    # dense.py replaces @ and np.linalg.solve in the kernels (no SciPy); a matrix whose first pivot is
    # tiny needs the row exchange, and a Newton matrix of the step's size (14) is solved to rounding
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(30, 14)), rng.normal(size=(30, 5))
    x, y = rng.normal(size=14), rng.normal(size=30)
    np.testing.assert_allclose(dense.matvec(a, x), a @ x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(dense.rmatvec(a, y), a.T @ y, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(dense.rmatmul(a, b), a.T @ b, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(dense.matmul(a[:5].T, b[:5]), a[:5].T @ b[:5], rtol=1e-13, atol=1e-13)
    m = rng.normal(size=(14, 14)) + 14 * np.eye(14)
    m[0, 0] = 1e-14
    rhs = rng.normal(size=14)
    got = dense.solve(m, rhs)
    np.testing.assert_allclose(got, np.linalg.solve(m, rhs), rtol=1e-11)
    assert np.max(np.abs(m @ got - rhs)) < 1e-12
