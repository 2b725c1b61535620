"""Third-party checks of an FMU file: fmpy's validation of the model description and
fmu-manipulation-toolbox's ``fmutool -check`` (the FMI standard's semantic rules)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path


def fmpy_problems(path: str | Path) -> list[str]:
    """What fmpy's validation finds wrong with the FMU at ``path`` (empty: nothing)."""
    from fmpy.validation import validate_fmu

    return [str(p) for p in validate_fmu(str(path))]


def fmutool_command() -> str | None:
    """The ``fmutool`` executable (fmu-manipulation-toolbox), or None where it is not installed."""
    beside = Path(sys.executable).parent / "fmutool"
    return shutil.which("fmutool") or (str(beside) if beside.exists() else None)


def fmutool_check(path: str | Path, timeout_s: float = 120) -> tuple[int, str]:
    """(exit status, output) of ``fmutool -input PATH -check``: 0 for an FMU without problems."""
    exe = fmutool_command()
    if exe is None:
        raise FileNotFoundError("fmutool is not installed (pip install fmu-manipulation-toolbox)")
    r = subprocess.run([exe, "-input", str(path), "-check"], capture_output=True, text=True, timeout=timeout_s)
    return r.returncode, r.stdout + r.stderr


_CHECK_ALL = """
import contextlib, io, json, sys
from fmu_manipulation_toolbox.cli.fmutool import fmutool
out = {}
for path in sys.argv[1:]:
    sys.argv = ["fmutool", "-input", path, "-check"]
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            fmutool()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out[path] = [code, buf.getvalue()]
print(json.dumps(out))
"""


def fmutool_check_all(paths, timeout_s: float = 300) -> dict[str, tuple[int, str]]:
    """``fmutool -input P -check`` of every path, in one Python process (fmutool's start-up once, not
    per FMU): {path: (exit status, output)}, the status as the command's."""
    import json

    if fmutool_command() is None:
        raise FileNotFoundError("fmutool is not installed (pip install fmu-manipulation-toolbox)")
    paths = [str(p) for p in paths]
    r = subprocess.run(
        [sys.executable, "-c", _CHECK_ALL, *paths], capture_output=True, text=True, timeout=timeout_s, check=True
    )
    return {k: (v[0], v[1]) for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items()}
