"""``biobot-cosim interop`` and ``demo``: the cell model across tools, and one joint on its own."""

from __future__ import annotations

from pathlib import Path

MODELS = ("LandCardiomyocyte", "HillTwitch")


def _cmd_interop(args) -> int:
    from ..cells import interop
    from ..fmi.build import fmu_file

    fmu2 = fmu_file(args.fmu2) if args.fmu2 else None  # a path or a builtin: name, as in a scenario
    fmu3 = fmu_file(args.fmu3) if args.fmu3 else None
    table, written = interop.compare(args.model, Path(args.output), fmu2, fmu3)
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
    p.add_argument("-o", "--output", default="results/interop", help="the table and figures (default results/interop)")
    p.add_argument(
        "--model",
        default="LandCardiomyocyte",
        choices=MODELS,
        help="the cell model (its FMUs from fmus/ and its Modelica twin in modelica/)",
    )
    p.add_argument("--fmu2", help="FMI 2.0 FMU, a path or builtin:<Model> (default: the built one of --model)")
    p.add_argument("--fmu3", help="FMI 3.0 FMU, a path or builtin:fmi3/<Model> (default: the built one of --model)")
    p.set_defaults(func=_cmd_interop)
    p = sub.add_parser("demo", help="one ventricular joint for 3 s: peak tension and a plot")
    p.add_argument("-o", "--output", default="results/demo", help="the CSV and plot (default results/demo)")
    p.set_defaults(func=_cmd_demo)
