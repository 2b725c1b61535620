"""The import's options and its name, checked before any work.

Takes ``--prepace-beats``, ``--solver``, ``--step``, ``--period`` and ``--name`` (or the model file's name);
gives the options as given (named in later messages, ``check_options``) and the FMU's name
(``checked_name``: its ``modelIdentifier``, model folder and FMU files), or an ``ImportFailure`` that
names the option.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from .build import OUTPUT_FOLDERS, PROJECT_FMUS
from .common import ImportFailure
from .solvers import MIN_STEP_S, SOLVERS

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
# the longest NAME: C keeps 63 significant characters of an identifier (C11 5.2.4.1), and the FMI standard
# asks a modelIdentifier to be a C name (its functions may be prefixed with it)
NAME_MAX = 63
# keywords of C (C11) and Modelica (3.6): not a modelIdentifier or a Modelica class name
KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for goto if inline int long
    register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while
    _Alignas _Alignof _Atomic _Bool _Complex _Generic _Imaginary _Noreturn _Static_assert _Thread_local
    algorithm and annotation block break class connect connector constant constrainedby der discrete each else
    elseif elsewhen encapsulated end enumeration equation expandable extends external false final flow for
    function if import impure in initial inner input loop model not operator or outer output package parameter
    partial protected public pure record redeclare replaceable return stream then true type when while within
    """.split()
)


def check_options(
    path: Path, prepace_beats: int, solver: str | None, step_s: float | None, period_s: float | None
) -> list[str]:
    """The options as the messages about the import's runs name them (``--step 1e-07``, ...)."""
    given = []
    if prepace_beats < 0:
        raise ImportFailure(f"{path}: --prepace-beats {prepace_beats}: must be >= 0")
    if prepace_beats:
        given.append(f"--prepace-beats {prepace_beats}")
    if solver is not None and solver not in SOLVERS:
        raise ImportFailure(f"{path}: --solver {solver!r}: must be one of {', '.join(SOLVERS)}")
    if step_s is not None:
        if not (math.isfinite(step_s) and step_s > 0):
            raise ImportFailure(f"{path}: --step {step_s!r}: must be a number > 0 s")
        if step_s < MIN_STEP_S:
            raise ImportFailure(
                f"{path}: --step {step_s:g}: finer than {MIN_STEP_S:g} s, a tenth of the error budget's 1 us "
                "reference: no model needs it, and each joint would cost 10 s or more per simulated second"
            )
        given.append(f"--step {step_s:g}")
    if period_s is not None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ImportFailure(f"{path}: --period {period_s!r}: must be a number > 0 s")
        given.append(f"--period {period_s:g}")
    return given


def checked_name(path: Path, name: str | None, contraction: str | None) -> str:
    """``name``, or the default from the file name, if it can be the imported model's name."""
    if name is None:
        name = default_name(path, contraction)
        why = name_problem(name)
        if why:
            raise ImportFailure(f"{path}: the FMU name {_shown_name(name)} (from the file name): {why}; give --name")
    else:
        why = name_problem(name)
        if why:
            raise ImportFailure(f"{path}: --name {_shown_name(name)}: {why}")
    return name


def default_name(path: Path, contraction: str | None) -> str:
    base = re.sub(r"[^A-Za-z0-9_]", "_", path.stem)
    base = base if base[:1].isalpha() else "M_" + base
    return base + ("_Land2017" if contraction else "")


def _shown_name(name: str) -> str:
    return repr(name) if len(name) <= 40 else f"{name[:24]!r}... ({len(name)} characters)"


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be an imported model's name (its FMU's modelIdentifier, its folder and FMU
    files in the output folder), or None."""
    if not name:
        return "empty: give the FMU's model identifier"
    if len(name) > NAME_MAX:
        return f"longer than {NAME_MAX} characters (the significant length of a C identifier)"
    if not _NAME.fullmatch(name):  # fullmatch: `$` lets a trailing newline pass
        return "must be a C identifier (letters, digits, _; a letter first)"
    if name in KEYWORDS:
        return "a keyword of C or Modelica, not an identifier"
    if name.lower() in OUTPUT_FOLDERS:
        return (
            f"the output folder's own {name.lower()}/ folder has this name: the model folder would replace it "
            "(names taken: " + ", ".join(OUTPUT_FOLDERS) + ")"
        )
    if name.lower() in {m.lower() for m in PROJECT_FMUS}:
        return "a project FMU has this name (" + ", ".join(PROJECT_FMUS) + ")"
    return None
