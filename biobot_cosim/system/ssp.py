"""The scenario as an SSP package (System Structure and Parameterization 1.0), and its check.

``export_ssp`` writes a zip with ``SystemStructure.ssd`` (eight cell components L_J1..R_J4, the
``mechanics`` component, every connection, the default experiment with the communication step)
and ``resources/``: the FMUs, one SSV parameter set per component (the cells' phase offset,
torque sign and phenotype parameters; the mechanics' scenario keys) and the scenario's own text.
Written with pyssp-standard and checked against the SSP schemas; written to a temporary file and
renamed, so a package that is there is complete.

What an SSP cannot say is carried or refused, never dropped: every key travels in the mechanics
component's ``scenario_json`` parameter (events, the controller and the environment act inside
the mechanics FMU, so they take effect in any master); the master algorithm is the importing
tool's (noted); a grid O2 field, a model-exchange cell FMU, unit conversions on the exchanged
values, a cell FMU without a gain input and ``cell.torque_from_tension`` (the orchestrator
multiplies that torque by the gain) are refused with the key named (``export_problems``).

``check_ssp`` reads a package back: the schemas, every component's FMU present and inside the
package, one component per name, every connector and parameter a variable of its FMU with the
right causality and type, one connection into each input. One clear ``FmuError`` for each
problem instead of a crash inside the importing tool.
"""

from __future__ import annotations

import functools
import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..cells.interface import bind
from ..cosim.coupling import CellBank, joint_start_values
from ..cosim.scenario import Scenario
from ..errors import FmuError, OutputError, ScenarioError
from ..fmi.build import BUILD_DIR
from ..fmi.description import load_model_description
from ..mechanics.robot import JOINT_IDS, JOINT_NAMES, SIDES
from ..paths import ensure_writable_file, refuse_to_replace
from .build import mechanics_fmu_path
from .mechanics_model import scalar_keys

MECHANICS = "mechanics"
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass
class Export:
    """What ``export_ssp`` wrote: the package, its components' FMUs and the notes on keys an SSP
    cannot express itself (carried in ``scenario_json``)."""

    path: Path
    fmus: dict[str, Path]  # component -> FMU file
    notes: list[str] = field(default_factory=list)
    connections: int = 0
    torque_scale: list[float] = field(default_factory=list)  # per joint: cell torque output -> N.m
    torque_outputs: list[str] = field(default_factory=list)  # per joint: the cell FMU's output connected


def grid_problems(scenario: Scenario, why: str) -> list[str]:
    """A grid O2 field (a file) cannot travel into an exported FMU or package: each place that asks for
    one (the environment, an event), naming its key and ``why``."""
    where, env, out = str(scenario.path), scenario.environment, []
    if env.kind == "grid":
        out.append(
            f"{where}: environment.grid_file: a grid O2 field ({env.grid_file}) cannot be exported: {why}; "
            "use a linear or radial field"
        )
    for i, ev in enumerate(scenario.settings.events):
        if ev.set == "environment.grid_file" or (ev.set == "environment.kind" and ev.value == "grid"):
            out.append(f"{where}: events[{i}]: {ev.set} = {ev.value!r}: a grid O2 field cannot be exported")
    return out


def export_problems(scenario: Scenario) -> list[str]:
    """Why the scenario cannot become an SSP package, each naming its key (empty: it can)."""
    where = str(scenario.path)
    cell = scenario.cell
    problems = grid_problems(scenario, "the mechanics FMU reads no file from the package")
    if cell.torque_from_tension:
        problems.append(
            f"{where}: cell.torque_from_tension: true cannot be exported: the orchestrator makes the torque "
            "from T_active and multiplies it by the arm's gain, which an SSP connection cannot do (use a cell "
            "FMU with a tau output)"
        )
    if cell.fmi_interface == "model-exchange":
        problems.append(
            f"{where}: cell.fmi_interface: 'model-exchange' cannot be exported: an SSP's masters step "
            "co-simulation FMUs (leave it at auto or co-simulation)"
        )
    for side in SIDES:
        for joint in JOINT_NAMES:
            ref, key = scenario.fmu_reference(side, joint)
            path = scenario.fmu_path_for(side, joint)
            md = load_model_description(path)
            if md.coSimulation is None:
                problems.append(f"{where}: {key}: {path.name} has no co-simulation interface; an SSP needs one")
            binding, bad = bind(path, cell.mapping, cell.torque_from_tension)
            if bad or binding is None:
                continue  # check_cell_models says what
            if not binding.name("gain"):
                problems.append(
                    f"{where}: {key}: {path.name} has no gain input: the orchestrator scales its torque by the arm "
                    "gain itself, which an SSP connection cannot do"
                )
            for role in ("lambda", "dlambda_dt", "gain"):
                if binding.name(role) and binding.factor(role) != 1.0:
                    problems.append(
                        f"{where}: cell.mapping.{role}: {path.name}'s {binding.name(role)} takes another unit "
                        f"(factor {binding.factor(role):g}); an exported SSP passes values unconverted"
                    )
    return list(dict.fromkeys(problems))


def _notes(scenario: Scenario) -> list[str]:
    sim, notes = scenario.simulation, []
    if sim.master != "jacobi":
        notes.append(
            f"simulation.master = {sim.master!r}: an SSP names no master algorithm; the importing tool's "
            "is used (libcosim's fixed step is Jacobi: both sides from the values at t_k)"
        )
    if scenario.settings.events:
        notes.append(
            f"events: {len(scenario.settings.events)} event(s) carried in mechanics.scenario_json; the mechanics "
            "FMU applies them (they change only its controller and O2 field)"
        )
    notes.append("output.*: carried in mechanics.scenario_json; what a tool records is its own choice")
    return notes


def _resource_names(paths: list[Path]) -> dict[Path, str]:
    """A distinct name under resources/ for each FMU file."""
    names: dict[Path, str] = {}
    used: set[str] = set()
    for p in paths:
        if p in names:
            continue
        stem, n = p.stem, 1
        name = f"{stem}.fmu"
        while name in used:
            n += 1
            name = f"{stem}_{n}.fmu"
        used.add(name)
        names[p] = name
    return names


def _ssv(path: Path, name: str, values: dict[str, object]) -> None:
    """One SSV parameter set (pyssp; no None attribute: it cannot write those)."""
    from pyssp_standard.ssv import SSV

    with SSV(path, mode="w") as ssv:
        ssv.ssv_elem.name = name
        for pname, value in values.items():
            if isinstance(value, bool):
                ssv.add_parameter(pname, "Boolean", value=str(value).lower())
            elif isinstance(value, int):
                ssv.add_parameter(pname, "Integer", value=value)
            elif isinstance(value, str):
                ssv.add_parameter(pname, "String", value=value)
            else:
                ssv.add_parameter(pname, "Real", value=repr(float(value)))
            typed = ssv.parameters[-1]["type_value"]  # pyssp keeps unit=None, which lxml cannot write
            typed.parameter = {k: str(v) for k, v in typed.parameter.items() if v is not None}


def _connector(name: str, kind: str, vtype: str = "Real"):
    from pyssp_standard.common_content_ssc import TypeReal, TypeString
    from pyssp_standard.ssd import Connector

    return Connector(name=name, kind=kind, type_=TypeReal(None) if vtype == "Real" else TypeString())


def export_ssp(scenario: Scenario, out: Path, build_dir: Path = BUILD_DIR, overwrite: bool = False) -> Export:
    """Write ``scenario`` as an SSP package at ``out`` (a file already there only with ``overwrite``).

    Raises:
        ScenarioError: a key the package cannot express (``export_problems``), each named.
        FmuError: the mechanics FMU is not built (``biobot-cosim fmu build``), or a cell FMU does not open.
        OutputError: ``out`` cannot be written, or exists and not ``overwrite``.
    """
    from pyssp_standard.common_content_ssc import Annotation
    from pyssp_standard.ssd import SSD, Component, Connection, DefaultExperiment, ParameterBinding, System

    problems = export_problems(scenario)
    if problems:
        raise ScenarioError(problems)
    mech_fmu = mechanics_fmu_path(build_dir)
    if not mech_fmu.is_file():
        raise FmuError(f"the mechanics FMU is not built ({mech_fmu}): run `biobot-cosim fmu build`")
    refuse_to_replace(out, "SSP package", overwrite)
    out = ensure_writable_file(out, "SSP package")
    out.parent.mkdir(parents=True, exist_ok=True)

    # what the run would set: the cells' parameters and bindings, their moment arms and torque scales
    cell = scenario.cell
    fmus = {j: scenario.fmu_path_for(j[0], j[2:]) for j in JOINT_IDS}
    bank = CellBank(scenario)
    try:
        moment_arm = bank.moment_arm_m.copy()
        torque_scale = bank.torque_scale.copy()
        torque_outputs: dict[str, str] = {}
    finally:
        bank.close()
    names = _resource_names(list(fmus.values()) + [mech_fmu])

    with tempfile.TemporaryDirectory(prefix="biobot_ssp_", dir=out.parent) as tmp:
        root = Path(tmp) / "pkg"
        res = root / "resources"
        res.mkdir(parents=True)
        for p, name in names.items():
            shutil.copyfile(p, res / name)
        (res / "scenario.toml").write_text(scenario.text)

        system = System(name=scenario.name)
        connections = []
        for side in SIDES:
            for i, joint in enumerate(JOINT_NAMES):
                jid = f"{side}_{joint}"
                binding, _ = bind(fmus[jid], cell.mapping, cell.torque_from_tension)
                comp = Component()
                comp.name, comp.component_type, comp.source = jid, FMU_TYPE, f"resources/{names[fmus[jid]]}"
                torque = binding.name("T_active" if cell.torque_from_tension else "tau")
                torque_outputs[jid] = torque
                inputs = {r: binding.name(r) for r in ("lambda", "dlambda_dt", "gain")}
                comp.connectors = [_connector(n, "input") for n in inputs.values()] + [_connector(torque, "output")]
                values = joint_start_values(scenario, side, i, binding)
                _ssv(res / f"{jid}.ssv", jid, values)
                pb = ParameterBinding(source=f"resources/{jid}.ssv")
                comp.parameter_bindings = [pb]
                system.elements.append(comp)
                connections += [
                    (MECHANICS, f"{jid}_lambda", jid, inputs["lambda"]),
                    (MECHANICS, f"{jid}_dlambda_dt", jid, inputs["dlambda_dt"]),
                    (MECHANICS, f"gain_{side}", jid, inputs["gain"]),
                    (jid, torque, MECHANICS, f"{jid}_tau_Nm"),
                ]
        mech = Component()
        mech.name, mech.component_type, mech.source = MECHANICS, FMU_TYPE, f"resources/{names[mech_fmu]}"
        outputs = sorted({c[1] for c in connections if c[0] == MECHANICS})
        mech.connectors = [_connector(f"{j}_tau_Nm", "input") for j in JOINT_IDS] + [
            _connector(n, "output") for n in outputs
        ]
        mech_values: dict[str, object] = {"scenario_json": json.dumps(scenario.settings.model_dump(mode="json"))}
        for name in scalar_keys():
            section, key = name.split(".", 1)
            mech_values[name] = getattr(getattr(scenario.settings, section), key)
        for k, jid in enumerate(JOINT_IDS):
            mech_values[f"{jid}_moment_arm_m"] = float(moment_arm[k])
            mech_values[f"{jid}_torque_scale"] = float(torque_scale[k])
        _ssv(res / f"{MECHANICS}.ssv", MECHANICS, mech_values)
        mech.parameter_bindings = [ParameterBinding(source=f"resources/{MECHANICS}.ssv")]
        system.elements.append(mech)
        system.connections = [
            Connection(start_element=a, start_connector=b, end_element=c, end_connector=d) for a, b, c, d in connections
        ]

        ssd_path = root / SSD_NAME
        with SSD(ssd_path, mode="w") as ssd:
            ssd.name, ssd.version = scenario.name, "1.0"
            ssd.system = system
            de = DefaultExperiment()
            de.start_time, de.stop_time = 0.0, scenario.simulation.duration_s
            de.annotations.add_annotation(_osp_step_annotation(Annotation, scenario.simulation.dt_comm_s))
            ssd.default_experiment = de
        _check_schemas(root)
        tmp_zip = Path(tmp) / "out.ssp"
        with zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(root).as_posix())
        try:
            tmp_zip.replace(out)  # complete, or not there
        except OSError as exc:
            raise OutputError(f"{out}: cannot write the package: {exc.strerror or exc}") from exc
    comps = {j: fmus[j] for j in JOINT_IDS} | {MECHANICS: mech_fmu}
    return Export(
        out,
        comps,
        _notes(scenario),
        len(connections),
        [float(x) for x in torque_scale],
        [torque_outputs[j] for j in JOINT_IDS],
    )


def _osp_step_annotation(Annotation, step_s: float):
    """The communication step where libcosim reads it (the OSP annotation of the default experiment)."""
    from lxml import etree as ET

    ns = "http://opensimulationplatform.com/SSP/OSPAnnotations"
    # libcosim reads the prefix itself (osp:), and a namespace declared on the element it reads counts
    # there as an attribute: declared on the annotation
    elem = ET.Element(
        "{http://ssp-standard.org/SSP1/SystemStructureCommon}Annotation",
        type="com.opensimulationplatform",
        nsmap={"osp": ns},
    )
    algo = ET.SubElement(elem, f"{{{ns}}}Algorithm")
    ET.SubElement(algo, f"{{{ns}}}FixedStepAlgorithm", baseStepSize=repr(step_s))
    return Annotation(elem)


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


def check_ssp(path: Path, folder: Path) -> Package:
    """Unpack the package at ``path`` into ``folder`` and check it: the schemas, each component's
    FMU there, every connection between variables that exist (output to input), every SSV
    parameter a parameter of its FMU.

    Raises:
        FmuError: the first problem, naming the package, the component and the variable.
    """
    from pyssp_standard.ssd import SSD

    path = Path(path)
    if not path.is_file():
        raise FmuError(f"{path}: no such SSP package")
    try:
        with zipfile.ZipFile(path) as z:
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
        for b in comp.parameter_bindings or []:
            ssv_path = folder / (b.source or "")
            if not ssv_path.is_file():
                raise FmuError(f"{path}: component {comp.name}: its parameter set {b.source!r} is not in the package")
            for name in _ssv_names(ssv_path):
                if variables[comp.name].get(name) != "parameter":
                    raise FmuError(
                        f"{path}: {b.source}: {name!r} is not a parameter of component {comp.name} ({fmu.name})"
                    )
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
    step = _osp_step(folder / SSD_NAME)
    stop = ssd.default_experiment.stop_time if ssd.default_experiment is not None else None
    return Package(folder, comps, conns, step, stop)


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


def _ssv_names(path: Path) -> list[str]:
    from pyssp_standard.ssv import SSV

    return [p["name"] for p in SSV(path, mode="r").parameters]


def _osp_step(ssd_path: Path) -> float | None:
    from lxml import etree as ET

    found = ET.parse(str(ssd_path)).getroot().xpath("//*[local-name()='FixedStepAlgorithm']/@baseStepSize")
    return float(found[0]) if found else None


def fmi_versions(package: Package) -> dict[str, str]:
    """Component -> FMI version of its FMU."""
    return {name: load_model_description(p).fmiVersion for name, p in package.components.items()}
