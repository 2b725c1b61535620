"""Command line: ``biobot-cosim fmu build|info|check``, ``demo`` and, with the orchestrator, ``run``,
``check``, ``report``, ``interop``. Parses arguments and prints; the work is in the modules."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .errors import BiobotError


def _cmd_fmu_build(args) -> int:
    from . import fmu_build

    results = fmu_build.build(build_dir=Path(args.build_dir))
    for (model, version), path in sorted(results.items()):
        print(f"{model} (FMI {version}.0): {path}")
    return 0


def _cmd_fmu_info(args) -> int:
    from .cell_fmu import load_model_description
    from .cell_interface import describe_fmu

    md = load_model_description(args.path)
    interfaces = [name for name, part in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange))
                  if part is not None]
    print(f"{args.path}: {md.modelName}, FMI {md.fmiVersion} ({', '.join(interfaces)}), "
          f"GUID {md.guid or md.instantiationToken}, {md.numberOfContinuousStates} states, "
          f"{md.numberOfEventIndicators or 0} event indicators")
    rows = describe_fmu(args.path)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"  {r['name']:<{width}}  {r['causality']:<11} {r['variability']:<10} {r['type']:<8} "
              f"[{r['unit']}]  start={r['start']}  {r['description']}")
    return 0


def _cmd_fmu_check(args) -> int:
    from .cell_interface import check_fmu

    status = 0
    for path in args.paths:
        problems = check_fmu(path, strict=args.strict)
        if problems:
            status = 1
            print(f"{path}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
        else:
            print(f"{path}: conforms to the cell-model interface{' (strict)' if args.strict else ''}")
    return status


def _cmd_demo(args) -> int:
    from .demo import run_demo

    r = run_demo(Path(args.output))
    print(f"peak T_active = {r['peak_T_active_kPa']:.3f} kPa at t = {r['t_peak_s']:.3f} s; "
          f"peak torque = {r['peak_tau_uNm']:.4f} uN.m")
    print(f"wrote {r['csv']} and {r['plot']}")
    return 0


def _cmd_interop(args) -> int:
    from . import fmu_build, interop

    fmu2 = Path(args.fmu2) if args.fmu2 else fmu_build.fmu_path(args.model, 2)
    fmu3 = Path(args.fmu3) if args.fmu3 else fmu_build.fmu_path(args.model, 3)
    traces = interop.run_all(fmu2, fmu3, modelica_model=f"BiobotCells.{args.model}")
    table, written = interop.report(traces, Path(args.output))
    print(table.to_string(index=False))
    for p in written:
        print(f"wrote {p}")
    return 0 if table.within_limit.all() else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="biobot-cosim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="build, inspect and check cell-model FMUs")
    fsub = fmu.add_subparsers(dest="fmu_command", required=True)
    p = fsub.add_parser("build", help="build the project's FMUs from fmus/ and print their paths")
    p.add_argument("--build-dir", default=str(Path(__file__).resolve().parent.parent / "build" / "fmus"))
    p.set_defaults(func=_cmd_fmu_build)
    p = fsub.add_parser("info", help="list an FMU's variables with causality, units and defaults")
    p.add_argument("path")
    p.set_defaults(func=_cmd_fmu_info)
    p = fsub.add_parser("check", help="check FMUs against the cell-model interface")
    p.add_argument("paths", nargs="+")
    p.add_argument("--strict", action="store_true", help="require the full LandCardiomyocyte contract")
    p.set_defaults(func=_cmd_fmu_check)

    p = sub.add_parser("interop", help="the cell model through fmpy (FMI 2.0, 3.0), libcosimpy and rumoca")
    p.add_argument("-o", "--output", default="results/interop")
    p.add_argument("--model", default="LandCardiomyocyte", choices=["LandCardiomyocyte", "HillTwitch"],
                   help="the cell model (its FMUs from fmus/ and its Modelica twin in modelica/)")
    p.add_argument("--fmu2", help="FMI 2.0 FMU (default: the built one of --model)")
    p.add_argument("--fmu3", help="FMI 3.0 FMU (default: the built one of --model)")
    p.set_defaults(func=_cmd_interop)

    p = sub.add_parser("demo", help="one ventricular joint for 3 s: peak tension and a plot")
    p.add_argument("-o", "--output", default="results/demo")
    p.set_defaults(func=_cmd_demo)

    try:
        from . import cli_run

        cli_run.add_commands(sub)
    except ImportError as exc:  # the orchestrator commands are optional until they exist
        if "cli_run" not in str(exc):
            raise
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BiobotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output went to `head` or similar, which stopped reading
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - Python flushes stdout at exit
        return 0


def console_main() -> None:
    """The ``biobot-cosim`` command: ``main``, then exit without running the finalisers of FMU
    binaries known to crash at exit (cell_fmu.exit_skipping_finalizers)."""
    from .cell_fmu import exit_skipping_finalizers

    sys.exit(exit_skipping_finalizers(main()))


if __name__ == "__main__":
    console_main()
