"""Whether a study called here would run again in every worker process: Dask starts its workers with
multiprocessing's spawn, which runs the ``__main__`` script again in each; found from the script's
text at the line its top level is running."""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def _rerun_main_file() -> Path | None:
    """The script that multiprocessing's spawn (how Dask starts its worker processes) runs again in
    every process it starts, or None: the rule of ``multiprocessing.spawn.get_preparation_data`` and
    ``_fixup_main_*`` (a module run with ``-m`` is run again unless it is a package's ``__main__``; a
    script is, unless it is IPython's launcher; an interactive session or ``-c`` has nothing to run)."""
    main = sys.modules.get("__main__")
    name = getattr(getattr(main, "__spec__", None), "name", None)
    if name is not None and (name == "__main__" or name.endswith(".__main__")):
        return None
    file = getattr(main, "__file__", None)
    if not isinstance(file, str) or Path(file).stem == "ipython":
        return None
    return Path(file)


def _guards(test: ast.expr) -> str | None:
    """Which branch of ``if test:`` runs only in the script's own process: "body" for
    ``__name__ == "__main__"`` (alone or in an ``and``), "orelse" for ``__name__ != "__main__"``."""
    if isinstance(test, ast.BoolOp) and isinstance(test.op, ast.And):
        return "body" if any(_guards(v) == "body" for v in test.values) else None
    if isinstance(test, ast.Compare) and len(test.ops) == 1:
        sides = [test.left, test.comparators[0]]
        names = any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides)
        main = any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides)
        if names and main:
            return {ast.Eq: "body", ast.NotEq: "orelse"}.get(type(test.ops[0]))
        listed = isinstance(test.comparators[0], ast.Tuple | ast.List | ast.Set) and any(
            isinstance(x, ast.Constant) and x.value == "__main__" for x in test.comparators[0].elts
        )
        if isinstance(test.left, ast.Name) and test.left.id == "__name__" and listed:  # __name__ in ("__main__",)
            return {ast.In: "body", ast.NotIn: "orelse"}.get(type(test.ops[0]))
    return None


def _guarded(statements: list[ast.stmt], line: int) -> bool:
    """Whether ``line`` lies, among ``statements``, inside an ``if __name__ == "__main__":`` branch."""
    for node in statements:
        if not node.lineno <= line <= (node.end_lineno or node.lineno):
            continue
        if isinstance(node, ast.If):
            branch = _guards(node.test)
            inside_body = any(s.lineno <= line <= (s.end_lineno or s.lineno) for s in node.body)
            if branch == ("body" if inside_body else "orelse") and line > node.test.end_lineno:
                return True
        for field in ("body", "orelse", "finalbody", "handlers"):
            children = getattr(node, field, None)
            if isinstance(children, list) and children and _guarded(children, line):
                return True
        for case in getattr(node, "cases", []) or []:  # match statements
            if _guarded(case.body, line):
                return True
    return False


def main_guard_problem(caller: str = "bc.study") -> str | None:
    """Why starting the embedded cluster here would start the study again in every worker process, or
    None: Dask starts its workers with multiprocessing's spawn, which runs the ``__main__`` script again in
    each; a call of ``caller`` from the script's top level, outside ``if __name__ == "__main__":``, would
    run there too (a traceback per worker). Found from the script's text at the line its top level is
    running (a call inside a function counts where the function was called from the top level)."""
    main = sys.modules.get("__main__")
    file = _rerun_main_file()
    if file is None or main is None:
        return None
    frame, line = sys._getframe(1), None
    while frame is not None:  # the script's own top level: the outermost of its frames
        if frame.f_globals is main.__dict__ and frame.f_code.co_name == "<module>":
            line = frame.f_lineno
        frame = frame.f_back
    if line is None:
        return None
    try:
        tree = ast.parse(file.read_bytes(), str(file))
    except (OSError, SyntaxError, ValueError):
        return None
    if _guarded(tree.body, line):
        return None
    return (
        f"{file}:{line}: {caller} starts Dask worker processes, and each runs this script again, which would "
        f'start the study again there: call it under `if __name__ == "__main__":` (or pass scheduler= a '
        "running Dask scheduler)"
    )


def in_worker_start() -> bool:
    """Whether this is a process that multiprocessing's spawn is starting, running the parent's script
    again (as ``__mp_main__``) at its top level: a study called there is one ``main_guard_problem``
    missed (a guard it does not know), and must not start."""
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__mp_main__":
            return True
        frame = frame.f_back
    return False
