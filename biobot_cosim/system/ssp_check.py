"""Reads an SSP package back and checks it (``check_ssp``): no entry outside it, the schemas, every
component's FMU present and inside the package, one component per name, every connector and parameter a
variable of its FMU with the right causality and type, one connection into each input and none left
unconnected, parameters typed, finite, in range and accepted by their FMUs, the packed scenario
valid, a positive step and stop time, FMI versions the named master imports. One clear ``FmuError``
for each problem instead of a crash inside the importing tool."""

from __future__ import annotations

import functools
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import FmuError
from ..fmi.description import load_model_description

SSD_NAME = "SystemStructure.ssd"


def _check_schemas(root: Path) -> None:
    """The SSD and every SSV against the SSP 1.0 schemas (pyssp); an FmuError naming the file."""
    from pyssp_standard.ssd import SSD
    from pyssp_standard.ssv import SSV

    files = [(root / SSD_NAME, SSD)] + [(p, SSV) for p in sorted((root / "resources").glob("*.ssv"))]
    for path, kind in files:
        try:
            doc = kind(path, mode="r")
            # pyssp's own check (doc.__check_compliance__) compiles the schema for every file: once here
            _schema(str(doc.schemas[doc.identifier])).validate(str(path), namespaces=doc.namespaces)
        except Exception as exc:  # noqa: BLE001 - lxml and xmlschema raise their own kinds
            raise FmuError(f"{path.name}: not a valid SSP file: {_first_line(exc)}") from None


@functools.lru_cache(maxsize=8)
def _schema(xsd: str):
    """pyssp's SSP schema at ``xsd``, compiled once per process (XSD 1.1 where its name says so, as pyssp)."""
    import xmlschema

    return xmlschema.XMLSchema11(xsd) if "11" in xsd else xmlschema.XMLSchema10(xsd)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


# -- reading a package back ------------------------------------------------------------------------
@dataclass
class Package:
    """An SSP package unpacked and checked: its folder, components (name -> FMU file) and connections."""

    folder: Path
    components: dict[str, Path]
    connections: list[tuple[str, str, str, str]]
    step_s: float | None
    stop_s: float | None


_CAUSALITY_OK = {"input": ("input",), "output": ("output",)}


# the masters a package is checked for, and the FMI versions each imports
MASTERS = {"libcosim": ("2",), "omsimulator": ("2", "3")}


def check_ssp(path: Path, folder: Path, master: str | None = None) -> Package:
    """Unpack the package at ``path`` into ``folder`` and check it: no entry outside the package, the
    schemas, each component's FMU there, every connection between variables that exist (output to
    input), every input of the mechanics and every declared input connector fed, every SSV parameter a
    parameter of its FMU, typed (no String: a master may drop it) and inside its FMU's range, the cells'
    parameter sets accepted by their FMUs, the packed scenario valid, a positive step and stop time;
    with ``master`` (``MASTERS``), only FMI versions that master imports.

    Raises:
        FmuError: the first problem, naming the package, the component and the variable.
    """
    from pyssp_standard.ssd import SSD

    path = Path(path)
    if master is not None and master not in MASTERS:
        raise FmuError(f"--master {master!r}: not one of {', '.join(MASTERS)}")
    if not path.is_file():
        raise FmuError(f"{path}: no such SSP package")
    try:
        with zipfile.ZipFile(path) as z:
            for name in z.namelist():  # before anything is written: an entry must stay inside the package
                parts = Path(name).parts
                if name.startswith(("/", "\\")) or Path(name).is_absolute() or ".." in parts or ":" in name:
                    raise FmuError(
                        f"{path}: the entry {name!r} lies outside the package (an absolute path or '..'): "
                        "a master that extracts it writes outside its folder"
                    )
            z.extractall(folder)
    except zipfile.BadZipFile as exc:
        raise FmuError(f"{path}: not a readable SSP package (a zip archive): {exc}") from None
    if not (folder / SSD_NAME).is_file():
        raise FmuError(f"{path}: no {SSD_NAME} in the package")
    try:
        _check_schemas(folder)
    except FmuError as exc:
        raise FmuError(f"{path}: {exc}") from None
    ssd = SSD(folder / SSD_NAME, mode="r")
    comps: dict[str, Path] = {}
    parameter_values: dict[str, dict[str, object]] = {}
    variables: dict[str, dict[str, str]] = {}
    types: dict[str, dict[str, str]] = {}
    inside = folder.resolve()
    for comp in ssd.system.elements:
        if comp.name in comps:
            raise FmuError(f"{path}: two components are named {comp.name!r}: a connection could not tell them apart")
        fmu = folder / (comp.source or "")
        if comp.source and inside not in fmu.resolve().parents:
            raise FmuError(f"{path}: component {comp.name}: its FMU {comp.source!r} is outside the package")
        if not comp.source or not fmu.is_file():
            raise FmuError(f"{path}: component {comp.name}: its FMU {comp.source!r} is not in the package")
        try:
            md = load_model_description(fmu)
        except FmuError:
            raise FmuError(f"{path}: component {comp.name}: {comp.source} is not a readable FMU") from None
        if md.fmiVersion != "2.0" and not md.fmiVersion.startswith("3"):
            raise FmuError(f"{path}: component {comp.name}: FMI {md.fmiVersion} is not supported")
        comps[comp.name] = fmu
        variables[comp.name] = {v.name: v.causality for v in md.modelVariables}
        types[comp.name] = {v.name: v.type for v in md.modelVariables}
        for k in comp.connectors or []:  # each declared connector: a variable of the FMU, of its causality and type
            causality = variables[comp.name].get(k.name)
            if causality is None:
                raise FmuError(f"{path}: component {comp.name}: connector {k.name!r} is no variable of {comp.source}")
            if k.kind in ("input", "output", "parameter") and k.kind != causality:
                raise FmuError(
                    f"{path}: component {comp.name}: connector {k.name!r} is declared {k.kind}, but the FMU's "
                    f"variable is {_a(causality)}"
                )
            declared = type(k.type_).__name__.removeprefix("Type") if k.type_ is not None else None
            actual = _ssp_type(types[comp.name].get(k.name))
            if declared and actual and declared != actual:
                raise FmuError(
                    f"{path}: component {comp.name}: connector {k.name!r} is declared {declared}, but the FMU's "
                    f"variable is {actual}"
                )
        if master is not None and md.fmiVersion.split(".")[0] not in MASTERS[master]:
            # what to change: the component's own key (the controller's FMU, the mechanics' version, the cells')
            fix = {
                "controller": "set controller.fmu to an FMI 2.0 controller FMU (builtin:DifferenceController)",
                "mechanics": "export it with the FMI 2.0 mechanics FMU (export_ssp's fmi_version=2, the default)",
            }.get(comp.name, "export it with FMI 2.0 cell FMUs (builtin:<Model>)")
            raise FmuError(
                f"{path}: component {comp.name}: {comp.source} is FMI {md.fmiVersion}, which {master} does not "
                f"import (FMI {' and '.join(v + '.0' for v in MASTERS[master])} only): {fix}"
            )
        by_name = {v.name: v for v in md.modelVariables}
        values: dict[str, object] = {}
        for b in comp.parameter_bindings or []:
            ssv_path = folder / (b.source or "")
            if not ssv_path.is_file():
                raise FmuError(f"{path}: component {comp.name}: its parameter set {b.source!r} is not in the package")
            for name, kind, value in _ssv_values(ssv_path):
                if variables[comp.name].get(name) != "parameter":
                    raise FmuError(
                        f"{path}: {b.source}: {name!r} is not a parameter of component {comp.name} ({fmu.name})"
                    )
                why = _value_problem(by_name[name], kind, value)
                if why:
                    raise FmuError(f"{path}: {b.source}: {name} = {value!r}: {why}")
                values[name] = value
        parameter_values[comp.name] = values
    conns, fed = [], {}
    for c in ssd.system.connections:
        ends = ((c.start_element, c.start_connector, "output"), (c.end_element, c.end_connector, "input"))
        for elem, conn, role in ends:
            if elem not in variables:
                raise FmuError(f"{path}: connection {_conn(c)}: no component {elem!r}")
            causality = variables[elem].get(conn)
            if causality is None:
                raise FmuError(
                    f"{path}: connection {_conn(c)}: component {elem} ({comps[elem].name}) has no variable {conn!r}"
                )
            if causality not in _CAUSALITY_OK[role]:
                raise FmuError(f"{path}: connection {_conn(c)}: {elem}.{conn} is {_a(causality)}, not {_a(role)}")
        end = (c.end_element, c.end_connector)
        if end in fed:
            raise FmuError(f"{path}: connections {fed[end]} and {_conn(c)} both feed {end[0]}.{end[1]}")
        fed[end] = _conn(c)
        conns.append((c.start_element, c.start_connector, c.end_element, c.end_connector))
    declared_inputs = [
        (comp.name, k.name) for comp in ssd.system.elements for k in (comp.connectors or []) if k.kind == "input"
    ]
    for name, fmu in comps.items():  # every input of the mechanics is the robot's: none may be left at its start
        if load_model_description(fmu).modelName == "BiobotMechanics":
            declared_inputs += [(name, v) for v, c in variables[name].items() if c == "input"]
    for end in dict.fromkeys(declared_inputs):
        if end not in fed:
            raise FmuError(
                f"{path}: input {end[0]}.{end[1]} is connected to nothing: the run would hold its start value "
                "throughout; connect it"
            )
    step = _osp_step(folder / SSD_NAME)
    if step is not None and not (step > 0 and step < float("inf")):
        raise FmuError(f"{path}: the communication step is {step!r} s: it must be > 0")
    de = ssd.default_experiment
    stop = de.stop_time if de is not None else None
    start = (de.start_time or 0.0) if de is not None else 0.0
    if stop is not None and not stop > start:
        raise FmuError(f"{path}: the default experiment stops at {stop!r} s, not after its start ({start!r} s)")
    for name, fmu in comps.items():
        if load_model_description(fmu).modelName == "BiobotMechanics":
            _check_packed_scenario(path, name, fmu, parameter_values.get(name, {}))
        else:
            _check_initialisation(path, name, fmu, parameter_values.get(name, {}))
    return Package(folder, comps, conns, step, stop)


def _ssv_values(path: Path) -> list[tuple[str, str, object]]:
    """(name, SSV type, value) of each parameter of an SSV file (Real values as floats, NaN included)."""
    from lxml import etree as ET

    out = []
    for p in ET.parse(str(path)).getroot().xpath("//*[local-name()='Parameter']"):
        typed = next((c for c in p if isinstance(c.tag, str)), None)
        if typed is None:
            continue
        kind = ET.QName(typed).localname
        raw = typed.get("value")
        if kind in ("Real", "Float64", "Float32"):
            value: object = float(raw) if raw is not None else None
        elif kind in ("Integer", "Int32"):
            value = int(raw) if raw is not None else None
        elif kind == "Boolean":
            value = raw in ("true", "1")
        else:
            value = raw
        out.append((p.get("name"), kind, value))
    return out


def _value_problem(variable, kind: str, value) -> str | None:
    """Why ``value`` (of SSV type ``kind``) cannot go to the FMU's ``variable`` (None: it can)."""
    import math

    if kind == "String":
        return (
            "a String parameter: a master may never hand it to the FMU (OMSimulator applies Boolean, Integer "
            "and Real values only), so a package carries none"
        )
    if isinstance(value, float):
        if not math.isfinite(value):
            return "not a finite number"
        low, high = getattr(variable, "min", None), getattr(variable, "max", None)
        if low is not None and value < float(low):
            return f"below the FMU's minimum {float(low):g} for {variable.name}"
        if high is not None and value > float(high):
            return f"above the FMU's maximum {float(high):g} for {variable.name}"
    return None


def _check_initialisation(path: Path, name: str, fmu: Path, values: dict[str, object]) -> None:
    """The component's FMU instantiated and initialised with its parameter set, as a master would: a
    value the FMU itself refuses (T_ref < 0) is named here, not in the master's log."""
    from ..fmi.instance import FmuInstance

    try:
        with FmuInstance(fmu, f"{name}_check") as inst:
            inst.initialize(0.0, values)
    except FmuError as exc:  # one line: what the FMU's own log says is wrong, else its error
        said = [
            ln.split("] ", 1)[1]
            for ln in str(exc).splitlines()
            if ln.strip().startswith("FMU log: [Error]") and "] fmi" not in ln
        ]
        why = "; ".join(said) or str(exc).splitlines()[0]
        raise FmuError(f"{path}: component {name}: its parameter set is refused by {fmu.name}: {why}") from None


def _check_packed_scenario(path: Path, name: str, fmu: Path, values: dict[str, object]) -> None:
    """The scenario the mechanics FMU will read (its resources' scenario.json, or a scenario_json value)
    with the typed parameters over it, validated as the FMU validates it."""
    from pydantic import ValidationError

    from ..cosim.scenario_validation import describe_problem
    from .mechanics_model import settings_from
    from .mechanics_slave import PACKED_SCENARIO

    text = str(values.get("scenario_json") or "")
    if not text.strip():
        with zipfile.ZipFile(fmu) as z:
            inner = f"resources/{PACKED_SCENARIO}"
            text = z.read(inner).decode() if inner in z.namelist() else ""
    overrides = {k: v for k, v in values.items() if "." in k}
    where = f"{path}: component {name}: its scenario"
    try:
        settings_from(text, overrides)
    except json.JSONDecodeError as exc:
        raise FmuError(f"{where} is not JSON: {exc}") from None
    except ValidationError as exc:
        problems = [p for err in exc.errors() for p in describe_problem(err, where)]
        raise FmuError(problems[0] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else "")) from None


def _ssp_type(fmi_type: str | None) -> str | None:
    """The SSP 1.0 connector type of an FMI 2.0 or 3.0 variable type (Float64 -> Real, Int32 -> Integer)."""
    if fmi_type is None:
        return None
    if fmi_type.startswith("Float"):
        return "Real"
    if fmi_type.startswith(("Int", "UInt")):
        return "Integer"
    return fmi_type


def _a(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


def _conn(c) -> str:
    return f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"


def _osp_step(ssd_path: Path) -> float | None:
    """The package's communication step: libcosim's annotation (and OMSimulator's, which must say the
    same: two masters stepping one package differently would be two runs)."""
    from lxml import etree as ET

    root = ET.parse(str(ssd_path)).getroot()
    osp = root.xpath("//*[local-name()='FixedStepAlgorithm']/@baseStepSize")
    oms = root.xpath("//*[local-name()='FixedStepMaster']/@stepSize")
    steps = {float(v) for v in osp + oms}
    if len(steps) > 1:
        raise FmuError(
            f"{ssd_path.name}: the step for libcosim (FixedStepAlgorithm baseStepSize {', '.join(osp)}) and for "
            f"OMSimulator (FixedStepMaster stepSize {', '.join(oms)}) differ: one package, one step"
        )
    return steps.pop() if steps else None


def fmi_versions(package: Package) -> dict[str, str]:
    """Component -> FMI version of its FMU."""
    return {name: load_model_description(p).fmiVersion for name, p in package.components.items()}
