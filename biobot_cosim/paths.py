"""Where things are: the package's data (scenarios, FMU and Modelica sources), the folder the
FMUs are built into, and the cache of compiled code.

The one module that knows the two layouts: an installed wheel carries ``scenarios/``, ``fmus/``
and ``modelica/`` inside the package; a checkout (an editable install) has them beside it.
Everything else asks here. It imports nothing of the package.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CHECKOUT_DIR = PACKAGE_DIR.parent


def _data(name: str) -> Path:
    installed = PACKAGE_DIR / name  # the wheel's copy (pyproject.toml maps the folder into the package)
    return installed if installed.is_dir() else CHECKOUT_DIR / name


SCENARIOS_DIR = _data("scenarios")
FMU_SOURCES = _data("fmus")
MODELICA_DIR = _data("modelica")
PAPER_CONDITIONS = ("AS", "VS", "AG", "VG")
PAPER_SCENARIOS = {name: SCENARIOS_DIR / "paper" / f"{name}.toml" for name in PAPER_CONDITIONS}


def _user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "biobot-cosim"


def running_from_checkout() -> bool:
    """True when the package runs from a source checkout (its fmus/ folder beside the package)."""
    return (CHECKOUT_DIR / "pyproject.toml").is_file() and (CHECKOUT_DIR / "fmus").is_dir()


# Built FMUs and the importer's native helper: the checkout's build/ folder, or (installed) the user's
# cache; BIOBOT_COSIM_BUILD_DIR overrides both.
BUILD_DIR = Path(
    os.environ.get("BIOBOT_COSIM_BUILD_DIR")
    or (CHECKOUT_DIR / "build" if running_from_checkout() else _user_cache_dir() / "build")
)
FMU_BUILD_DIR = BUILD_DIR / "fmus"

# Machine code of the compiled (numba) functions: one folder per user, shared by every checkout and
# install of the same sources (biobot_cosim/compiled.py); BIOBOT_COSIM_CACHE_DIR overrides.
CACHE_DIR = Path(os.environ.get("BIOBOT_COSIM_CACHE_DIR") or _user_cache_dir())
COMPILED_CACHE_DIR = CACHE_DIR / "compiled"


def native_library(name: str, build_dir: Path | None = None) -> Path:
    """Where the FMU build puts the importer's native helper ``name`` (a shared library)."""
    import sys

    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    return (build_dir or FMU_BUILD_DIR) / "native" / f"{name}{suffix}"
