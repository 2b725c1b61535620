"""``biobot-cosim export-ssp`` and ``export-fmu``: the robot as an SSP package, or as one FMU."""

from __future__ import annotations

from pathlib import Path


def _cmd_export_ssp(args) -> int:
    from ..api.runs import checked_scenario as load_checked  # a file or a packaged name (paper:VS)
    from ..system.ssp import export_ssp

    sc = load_checked(args.scenario, args.set)
    result = export_ssp(sc, Path(args.output), overwrite=args.overwrite)
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {result.path} ({len(result.fmus)} components, {result.connections} connections)")
    return 0


def _cmd_export_fmu(args) -> int:
    from ..api.runs import checked_scenario as load_checked  # a file or a packaged name (paper:VS)
    from ..system.robot_export import export_robot_fmu
    from ..system.robot_fmu import OUTPUTS
    from ..system.ssp_problems import stop_at_target_note

    sc = load_checked(args.scenario, args.set)
    path = export_robot_fmu(sc, Path(args.output), overwrite=args.overwrite)
    for note in stop_at_target_note(sc, "an FMU"):
        print(f"note: {note}")
    print(f"wrote {path} (inputs gain_L, gain_R; outputs {', '.join(OUTPUTS)})")
    return 0


def _cmd_check_ssp(args) -> int:
    import tempfile

    from ..system.ssp_check import check_ssp

    with tempfile.TemporaryDirectory(prefix="biobot_ssp_check_") as tmp:
        package = check_ssp(Path(args.package), Path(tmp), master=args.master)
    print(
        f"{args.package}: {len(package.components)} components, {len(package.connections)} connections: "
        "the schemas, resources, connectors, parameters and scenario check"
    )
    return 0


def add_commands(sub) -> None:
    for name, func, default, what in (
        ("export-ssp", _cmd_export_ssp, "robot.ssp", "the scenario as an SSP package (cells, mechanics, connections)"),
        ("export-fmu", _cmd_export_fmu, "robot.fmu", "the whole robot as one co-simulation FMU (FMI 2.0)"),
    ):
        p = sub.add_parser(name, help=what)
        p.add_argument("scenario", help="a scenario file")
        p.add_argument("-o", "--output", default=default, help=f"the file to write (default {default})")
        p.add_argument("--overwrite", action="store_true", help="replace the file if it exists (else refused)")
        p.add_argument(
            "--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key, as for run"
        )
        p.set_defaults(func=func)
    p = sub.add_parser("check-ssp", help="check an SSP package: schemas, resources, connections, parameters")
    p.add_argument("package", help="an .ssp file")
    p.add_argument(
        "--master",
        choices=("libcosim", "omsimulator"),
        help="also refuse what this master cannot import (libcosim: FMI 2.0 FMUs only)",
    )
    p.set_defaults(func=_cmd_check_ssp)
