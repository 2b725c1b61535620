"""Compiled code: numba's is cached once per user and per content of its sources, not per checkout;
the kernels every step calls come from the AOT module built at set-up (``biobot-cosim compile``),
which gives the same numbers as numba's versions and is never used for changed sources."""

from pathlib import Path

import numpy as np
import pytest

from biobot_cosim import compiled
from biobot_cosim.cosim.kernels import aot_in_use
from biobot_cosim.mechanics import dense, force_laws
from biobot_cosim.paths import COMPILED_CACHE_DIR

KERNELS = {
    "biobot_cosim.mechanics.implicit_step.run_steps",
    "biobot_cosim.mechanics.implicit_step.step",
    "biobot_cosim.mechanics.leg_kinematics.forward_kinematics",
    "biobot_cosim.mechanics.leg_kinematics.leg_points_and_jacobian",
    "biobot_cosim.mechanics.leg_kinematics.state_in_range",
    "biobot_cosim.cosim.coupling._cell_inputs",
    "biobot_cosim.cosim.coupling._cell_outputs",
    "biobot_cosim.cosim.coupling.gather_metric_row",
    "biobot_cosim.cosim.recorder.gather_row",
}


def test_the_compiled_laws_are_cached_in_the_users_cache_by_content():
    assert compiled.LOCATOR_INSTALLED
    path = Path(force_laws.forward_law._cache._cache_path)
    assert COMPILED_CACHE_DIR in path.parents  # not a __pycache__ beside the checkout's sources
    # the folder is named after the content of the sources: another checkout of the same sources finds it
    assert path.name == f"mechanics-{compiled._folder_digest(Path(force_laws.__file__).parent)}"


@pytest.mark.slow  # a process of its own and a comparison with numba (about 2.5 s): the slow tier, which CI runs too
def test_a_run_uses_the_aot_kernels_imports_neither_numba_nor_scipy_and_matches_numba():
    # make fmus built the AOT module: a run finds every kernel in it and never loads numba (0.7 s of
    # start-up) nor SciPy (BLAS, LAPACK: 0.18 s); numba's versions of the same sources give the same
    # state after 1 s of crawling (the same LLVM code of the same functions, without fast-math: equal
    # to rounding; 1e-12 of the millimetre-scale coordinates leaves room for another CPU target)
    aot = aot_in_use(1.0)
    assert aot["aot"] == dict.fromkeys(KERNELS, True)
    assert aot["imported"] == []
    jit = aot_in_use(1.0, env={"BIOBOT_COSIM_AOT": "0"})
    assert jit["aot"] == dict.fromkeys(KERNELS, False) and "numba" in jit["imported"]
    np.testing.assert_allclose(aot["q"], jit["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(aot["row"], jit["row"], rtol=1e-12, atol=1e-18)
    assert aot["q"][0] > 0.05  # it crawled: the body 0.07 mm along x in its first second


def _as_if_edited(name: str) -> str:
    """Code for aot_in_use's ``before``: the file ``name`` as if edited since the module was built."""
    return (
        "from biobot_cosim import compiled\n"
        "real = compiled._file_digest.__wrapped__\n"
        f"compiled._file_digest = lambda path: b'edited' if path.name == {name!r} else real(path)\n"
    )


@pytest.mark.slow  # a process of its own (about 2 s): the slow tier, which CI runs too
def test_kernels_whose_sources_changed_are_numbas_not_the_stale_aot_versions():
    # force_laws.py (which the step calls into) as if edited: the step's kernels are not in the module
    # under that digest, so they are numba's; the first call of one makes every kernel numba's (numba's
    # code may only call numba's), and the run is the same
    got = aot_in_use(0.3, before=_as_if_edited("force_laws.py"))
    assert got["aot"] == dict.fromkeys(KERNELS, False) and "numba" in got["imported"]
    # world.py, which no kernel's machine code comes from, as if edited: every kernel stays AOT
    kept = aot_in_use(0.3, before=_as_if_edited("world.py"))
    assert kept["aot"] == dict.fromkeys(KERNELS, True) and kept["imported"] == []
    np.testing.assert_allclose(got["q"], kept["q"], rtol=0, atol=1e-12)


def test_wrong_argument_types_are_refused_by_the_checked_aot_functions():
    # an AOT function checks nothing (a strided array is read as if contiguous, an int32 array can
    # crash the process); the tests run with BIOBOT_COSIM_AOT_CHECK=1 (conftest), which checks the
    # first 200 calls of every kernel against its signature
    checks = dict(compiled._argument_checks("i8(f8, i8, b1, f8[::1], f8[:, :], i8[::1])"))
    assert checks["f8"](np.float64(2.0)) and checks["f8"](3) and not checks["i8"](2.0)
    assert checks["b1"](np.bool_(True)) and not checks["b1"](1)
    assert checks["f8[::1]"](np.zeros(3)) and not checks["f8[::1]"](np.zeros(6)[::2])
    assert checks["f8[:, :]"](np.zeros((3, 4))[:, ::2]) and not checks["f8[:, :]"](np.zeros(3))
    assert not checks["i8[::1]"](np.zeros(3, dtype=np.int32))
    fast = compiled._checked(lambda *a: "called", "b1(f8[::1], i8[::1])", "kernel", calls=2)
    assert fast(np.zeros(2), np.zeros(2, dtype=np.int64)) == "called"
    with pytest.raises(TypeError, match=r"kernel: argument 1 is int32, 1 dimensions.*says i8\[::1\]"):
        fast(np.zeros(2), np.zeros(2, dtype=np.int32))
    assert fast(np.zeros(2), np.zeros(2, dtype=np.int32)) == "called"  # past its first two calls: unchecked


def test_the_written_out_product_and_solve_match_numpy():
    # dense.py replaces @ and np.linalg.solve in the kernels (no SciPy); a matrix whose first pivot is
    # tiny needs the row exchange, and a Newton matrix of the step's size (14) is solved to rounding
    rng = np.random.default_rng(1)
    a, x = rng.normal(size=(30, 14)), rng.normal(size=14)
    np.testing.assert_allclose(dense.matvec(a, x), a @ x, rtol=1e-13, atol=1e-13)
    m = rng.normal(size=(14, 14)) + 14 * np.eye(14)
    m[0, 0] = 1e-14
    rhs = rng.normal(size=14)
    got = dense.solve(m, rhs)
    np.testing.assert_allclose(got, np.linalg.solve(m, rhs), rtol=1e-11)
    assert np.max(np.abs(m @ got - rhs)) < 1e-12
    # a singular matrix: NaN (the step's line search then fails and the step is split), no exception
    m[:, 3] = 0.0
    assert np.all(np.isnan(dense.solve(m, rhs)))
