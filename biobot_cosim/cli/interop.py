"""``biobot-cosim interop`` and ``demo``: the cell model across tools, and one joint on its own."""

from __future__ import annotations

from pathlib import Path

MODELS = ("LandCardiomyocyte", "HillTwitch")
DEFAULT_OUTPUT = "results/interop"


def _cmd_interop_system(args) -> int:
    from ..system.interop import compare_system

    out = Path(args.output or "results/interop-system")
    from ..api.runs import scenario_file

    result = compare_system(  # a file or paper:VS
        scenario_file(args.system), out, args.duration, args.overwrite, args.master or "libcosim"
    )
    width = max(len(r["master"]) for r in result.table)
    for r in result.table:
        limit = "" if r["limit"] is None else f"  limit {r['limit']:g}  {'ok' if r['within'] else 'BEYOND'}"
        print(f"{r['master']:<{width}}  {r['quantity']:<11}  {r['difference']:.3g}{limit}")
    for p in result.written:
        print(f"wrote {p}")
    if not result.ok:
        print("a master and the native Jacobi run disagree beyond the limit", flush=True)
        for note in result.notes:
            print(f"note: {note}", flush=True)
    return 0 if result.ok else 1


def _cmd_interop(args) -> int:
    if args.system:
        unused = [o for o, v in (("--model", args.model), ("--fmu2", args.fmu2), ("--fmu3", args.fmu3)) if v]
        if unused:
            from ..errors import BiobotError

            raise BiobotError(
                f"{', '.join(unused)}: {'goes' if len(unused) == 1 else 'go'} with the cell-model comparison "
                "(interop without --system); --system compares the whole robot of its scenario"
            )
        return _cmd_interop_system(args)
    if args.master is not None:
        from ..errors import BiobotError

        raise BiobotError("--master goes with --system SCENARIO (the whole robot in another FMI master)")
    args.model = args.model or MODELS[0]
    if args.duration is not None:
        from ..errors import BiobotError

        raise BiobotError("--duration goes with --system SCENARIO")
    from ..cells import interop
    from ..errors import BiobotError
    from ..fmi.build import fmu_file

    found = {}
    for option, ref in (("--fmu2", args.fmu2), ("--fmu3", args.fmu3)):
        try:
            found[option] = fmu_file(ref) if ref else None  # a path or a builtin: name, as in a scenario
        except BiobotError as exc:
            raise type(exc)(f"{option}: {exc}") from None
        if found[option] is not None and not found[option].is_file():
            raise BiobotError(f"{option}: {ref}: no such FMU file")
    out = Path(args.output or DEFAULT_OUTPUT)
    table, written = interop.compare(args.model, out, found["--fmu2"], found["--fmu3"], args.overwrite)
    print(table.to_string(index=False))
    for p in written:
        print(f"wrote {p}")
    return 0 if table.within_limit.all() else 1


def _cmd_demo(args) -> int:
    from ..cells.demo import run_demo

    r = run_demo(Path(args.output))
    print(
        f"peak T_active = {r['peak_T_active_kPa']:.3f} kPa at t = {r['t_peak_s']:.3f} s; "
        f"peak torque = {r['peak_tau_uNm']:.4f} uN.m"
    )
    print(f"wrote {r['csv']} and {r['plot']}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("interop", help="the cell model through fmpy (FMI 2.0, 3.0), libcosimpy and rumoca")
    p.add_argument(
        "-o",
        "--output",
        help="the table and figures (default results/interop; with --system results/interop-system)",
    )
    p.add_argument(
        "--model",
        choices=MODELS,
        help="the cell model (its FMUs from fmus/ and its Modelica twin in modelica/; default LandCardiomyocyte)",
    )
    p.add_argument("--fmu2", help="FMI 2.0 FMU, a path or builtin:<Model> (default: the built one of --model)")
    p.add_argument("--fmu3", help="FMI 3.0 FMU, a path or builtin:fmi3/<Model> (default: the built one of --model)")
    p.add_argument(
        "--system",
        metavar="SCENARIO",
        help="instead: the whole robot exported as SSP, run in another master (--master) against the native one",
    )
    p.add_argument("--duration", type=float, help="with --system: the simulated time [s] (default: the scenario's)")
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier comparison's files in -o (else refused)"
    )
    p.add_argument(
        "--master",
        choices=("libcosim", "omsimulator", "all"),
        help="with --system: the FMI master(s) to run the package in (default libcosim; omsimulator needs its "
        "Python package, docs/interop.md)",
    )
    p.set_defaults(func=_cmd_interop)
    p = sub.add_parser("demo", help="one ventricular joint for 3 s: peak tension and a plot")
    p.add_argument("-o", "--output", default="results/demo", help="the CSV and plot (default results/demo)")
    p.set_defaults(func=_cmd_demo)
