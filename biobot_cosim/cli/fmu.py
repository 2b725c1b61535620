"""``biobot-cosim fmu build|info|check``: the project's FMUs and any FMU's fit to the cell-model
interface."""

from __future__ import annotations

from pathlib import Path


def _cmd_build(args) -> int:
    from ..cells.importer import output_folder_problem
    from ..errors import OutputError
    from ..fmi import build

    if args.build_dir is not None and not args.build_dir.strip():
        raise OutputError("--build-dir '': empty: name the folder to build into (or leave the option out)")
    build_dir = Path(args.build_dir) if args.build_dir else build.BUILD_DIR
    why = output_folder_problem(build_dir)  # checked before CMake runs: nothing half-built
    if why:
        raise OutputError(f"{build_dir}: build folder {why}")
    results = build.build(build_dir=build_dir)
    for (model, version), path in sorted(results.items()):
        print(f"{model} (FMI {version}.0): {path}")
    from ..system.build import build_mechanics_fmus  # the robot's mechanics (Python)

    mechanics, notes = build_mechanics_fmus(build_dir)
    for version, path in mechanics.items():
        print(f"BiobotMechanics (FMI {version}.0, Python host): {path}")
    for note in notes:
        print(f"note: {note}")
    return 0


def _one_line(exc: Exception) -> str:
    """An error's message on one line (fmpy's schema validation lists its findings one a line)."""
    return " ".join(str(exc).split())


def _unusable(reference: str, path: Path) -> str | None:
    """Why the FMU a reference names cannot be read at all (bad input, exit 2), or None: an empty
    name, no such file, a folder, not a zip archive, a model description that does not load."""
    from ..errors import FmuError
    from ..fmi.description import load_model_description

    if not reference.strip():
        return "empty: name an .fmu file or a project FMU (builtin:LandCardiomyocyte, ...)"
    if not path.exists():
        return "no such file" + ("; build it: biobot-cosim fmu build" if reference.startswith("builtin:") else "")
    if path.is_dir():
        return "a folder, not an FMU"
    try:
        load_model_description(path)
    except FmuError as exc:
        text = _one_line(exc)  # "PATH: why" or "PATH is not an FMU (...)": the why, as the caller names the file
        for head in (f"{path}: ", f"{path} is "):
            if text.startswith(head):
                return text[len(head) :]
        return text
    return None


def _shown(reference: str, path: Path) -> str:
    """An FMU as the user named it, with its file where that was a ``builtin:`` name."""
    if not reference.strip():
        return repr(reference)  # '' rather than nothing at all
    return reference if str(path) == reference else f"{reference} ({path})"


def _cmd_info(args) -> int:
    from ..cells.interface import describe_fmu
    from ..errors import FmuError
    from ..fmi.build import fmu_file
    from ..fmi.description import instantiation_token, load_model_description

    path = fmu_file(args.path)
    why = _unusable(args.path, path)
    if why:
        raise FmuError(f"{_shown(args.path, path)}: {why}")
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
    width = max((len(r["name"]) for r in rows), default=0)
    for r in rows:
        print(
            f"  {r['name']:<{width}}  {r['causality']:<11} {r['variability']:<10} {r['type']:<8} "
            f"[{r['unit']}]  start={r['start']}  {r['description']}"
        )
    return 0


def _cmd_check(args) -> int:
    from ..cells.interface import check_fmu
    from ..controllers.fmu import check_controller_fmu
    from ..controllers.settings import MAX_SENSORS
    from ..errors import FmuError
    from ..fmi.build import fmu_file
    from .run import summary_line

    if args.sensors is not None and not args.controller:
        raise FmuError(f"--sensors {args.sensors}: only with --controller (the O2 inputs of a controller FMU)")
    if args.sensors is not None and not 1 <= args.sensors <= MAX_SENSORS:
        raise FmuError(
            f"--sensors {args.sensors}: give 1 to {MAX_SENSORS} sensors (controller.sensors_m holds at most "
            f"{MAX_SENSORS}), or leave it out for the two anterior legs (inputs O2_L, O2_R)"
        )
    failed, unusable = 0, 0
    for reference in args.paths:
        try:
            path = fmu_file(reference)
        except FmuError as exc:  # a builtin: name of no project FMU: bad input, as a missing file is
            print(f"{reference}: {exc}")
            failed, unusable = failed + 1, unusable + 1
            continue
        else:
            why = _unusable(reference, path)
            if why:  # bad input (exit 2), not an FMU that misses the interface (exit 1)
                print(f"{_shown(reference, path)}: {why}")
                failed, unusable = failed + 1, unusable + 1
                continue
            if args.controller:
                problems = check_controller_fmu(path, args.sensors or 0)
            else:
                problems = check_fmu(path, strict=args.strict, load_binary=True)
        if problems:
            failed += 1
            print(f"{_shown(reference, path)}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
        else:
            strict = " (strict)" if args.strict else ""
            what = "the controller interface" if args.controller else "the cell-model interface"
            print(f"{_shown(reference, path)}: conforms to {what}{strict}")
    if len(args.paths) > 1:
        print(summary_line(failed, len(args.paths), "FMUs", "do not conform", "conform"))
    return 2 if unusable else 1 if failed else 0


def _cmd_import(args) -> int:
    from ..cells import importer
    from ..errors import FmuError

    for option, value, what in (("-o", args.output, "the output folder"), ("--mapping", args.mapping, "a file")):
        if value is not None and not value.strip():
            raise importer.ImportFailure(f"{args.model}: {option} '': empty: name {what} (or leave the option out)")
    mapping = importer.read_mapping_file(args.mapping) if args.mapping else {}
    mapping.update(importer.parse_map_options(args.map or [], args.model))
    # SIGTERM arrives as KeyboardInterrupt, as Ctrl-C does (cli.main): nothing half-built is left
    result = importer.import_model(
        args.model,
        name=args.name,
        mapping=mapping,
        contraction=args.contraction,
        prepace_beats=args.prepace_beats,
        output_dir=Path(args.output) if args.output else importer.DEFAULT_OUTPUT_DIR,
        solver=args.solver,
        step_s=args.step,
        period_s=args.period,
    )
    missing = [str(path) for path in result.fmus.values() if not path.is_file()]
    if missing:  # never a "conforms" line for a file that is not there
        raise FmuError(f"{args.model}: the import's FMUs are not there: {', '.join(missing)}")
    print(f"{args.model} -> {result.folder}")
    print("  roles: " + ", ".join(f"{r} = {v}" for r, v in result.roles.items()))
    for note in result.notes:
        print(f"  note: {note}")
    beat = result.beat
    print(
        f"  beat at rest: peak T_active {beat['peak_T_active_kPa']:.4g} kPa at {1e3 * beat['time_to_peak_s']:.1f} ms"
        + (f", Ca {beat['Ca_min_uM']:.3g}..{beat['Ca_max_uM']:.3g} uM" if "Ca_min_uM" in beat else "")
    )
    for version, path in sorted(result.fmus.items()):
        print(f"{result.name} (FMI {version}.0): {path}: conforms to the cell-model interface")
    return 0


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
    p.add_argument(
        "--controller",
        action="store_true",
        help="check against the controller interface instead (O2 inputs, gain_L and gain_R outputs)",
    )
    p.add_argument(
        "--sensors",
        type=int,
        default=None,
        metavar="N",
        help="with --controller: N sensors, 1 to 16 (inputs O2_1..O2_N; default the two legs, O2_L and O2_R)",
    )
    p.set_defaults(func=_cmd_check)
    p = fsub.add_parser(
        "import", help="turn a CellML or Myokit (.mmt) cell model into cell FMUs (FMI 2.0, 3.0); docs/cell-import.md"
    )
    p.add_argument("model", help="a CellML (1.0, 1.1, 2.0) or Myokit .mmt file")
    p.add_argument("--name", help="the FMU's model identifier (default: from the file name)")
    p.add_argument(
        "--map",
        action="append",
        metavar="ROLE=VARIABLE",
        help="lambda, dlambda_dt, tension or calcium = component.variable",
    )
    p.add_argument("--mapping", metavar="FILE.toml", help="a [roles] table of ROLE = 'component.variable'")
    p.add_argument("--contraction", metavar="builtin:Land2017", help="join the model's Ca2+ to the project's Land 2017")
    p.add_argument("--prepace-beats", type=int, default=0, metavar="N", help="pre-pace N beats to a steady state")
    p.add_argument("--period", type=float, metavar="S", help="pacing period [s] (default: the model's stimulus period)")
    p.add_argument("--solver", choices=("rush-larsen", "rk4"), help="default: rush-larsen where the model has gates")
    p.add_argument(
        "--step", type=float, metavar="S", help="the solver's internal step [s] (default: by its error budget)"
    )
    p.add_argument("-o", "--output", metavar="DIR", help="output folder (default: build/imported)")
    p.set_defaults(func=_cmd_import)
