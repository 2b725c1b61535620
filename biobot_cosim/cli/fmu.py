"""``biobot-cosim fmu build|info|check``: the project's FMUs and any FMU's fit to the cell-model
interface."""

from __future__ import annotations

from pathlib import Path


def _cmd_build(args) -> int:
    from ..fmi import build

    results = build.build(build_dir=Path(args.build_dir) if args.build_dir else build.BUILD_DIR)
    for (model, version), path in sorted(results.items()):
        print(f"{model} (FMI {version}.0): {path}")
    return 0


def _shown(reference: str, path: Path) -> str:
    """An FMU as the user named it, with its file where that was a ``builtin:`` name."""
    return reference if str(path) == reference else f"{reference} ({path})"


def _cmd_info(args) -> int:
    from ..cells.interface import describe_fmu
    from ..fmi.build import fmu_file
    from ..fmi.description import instantiation_token, load_model_description

    path = fmu_file(args.path)
    md = load_model_description(path)
    interfaces = [
        name
        for name, part in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange))
        if part is not None
    ]
    print(
        f"{_shown(args.path, path)}: {md.modelName}, FMI {md.fmiVersion} ({', '.join(interfaces)}), "
        f"GUID {instantiation_token(md)}, {md.numberOfContinuousStates} states, "
        f"{md.numberOfEventIndicators or 0} event indicators"
    )
    rows = describe_fmu(path)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(
            f"  {r['name']:<{width}}  {r['causality']:<11} {r['variability']:<10} {r['type']:<8} "
            f"[{r['unit']}]  start={r['start']}  {r['description']}"
        )
    return 0


def _cmd_check(args) -> int:
    from ..cells.interface import check_fmu
    from ..errors import FmuError
    from ..fmi.build import fmu_file
    from .run import summary_line

    failed, unusable = 0, 0
    for reference in args.paths:
        try:
            path = fmu_file(reference)
        except FmuError as exc:  # a builtin: name of no project FMU
            path, problems = Path(reference), [str(exc)]
        else:
            if not path.is_file():  # bad input (exit 2), not an FMU that misses the interface (exit 1)
                why = "a folder, not an FMU" if path.is_dir() else "no such file"
                print(f"{_shown(reference, path)}: {why}")
                failed, unusable = failed + 1, unusable + 1
                continue
            problems = check_fmu(path, strict=args.strict, load_binary=True)
        if problems:
            failed += 1
            print(f"{_shown(reference, path)}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
        else:
            strict = " (strict)" if args.strict else ""
            print(f"{_shown(reference, path)}: conforms to the cell-model interface{strict}")
    if len(args.paths) > 1:
        print(summary_line(failed, len(args.paths), "FMUs", "do not conform", "conform"))
    return 2 if unusable else 1 if failed else 0


def add_commands(sub) -> None:
    fmu = sub.add_parser("fmu", help="build, inspect and check cell-model FMUs")
    fsub = fmu.add_subparsers(dest="fmu_command", required=True)
    p = fsub.add_parser("build", help="build the project's FMUs from their sources and print their paths")
    p.add_argument("--build-dir", help="where to put them (default: build/fmus in a checkout, else the user's cache)")
    p.set_defaults(func=_cmd_build)
    p = fsub.add_parser("info", help="list an FMU's variables with causality, units and defaults")
    p.add_argument("path", help="an .fmu file or a project FMU's name (builtin:LandCardiomyocyte, ...)")
    p.set_defaults(func=_cmd_info)
    p = fsub.add_parser("check", help="check FMUs against the cell-model interface (exit 1 on problems)")
    p.add_argument("paths", nargs="+", help=".fmu files or project FMUs' names (builtin:HillTwitch, ...)")
    p.add_argument("--strict", action="store_true", help="require the full LandCardiomyocyte contract")
    p.set_defaults(func=_cmd_check)
