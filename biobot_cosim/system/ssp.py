"""The scenario as an SSP package (System Structure and Parameterization 1.0), and its check.

``export_ssp`` writes a zip with ``SystemStructure.ssd`` (eight cell components L_J1..R_J4, the
``mechanics`` component, every connection, the default experiment with the communication step)
and ``resources/``: the FMUs, one SSV parameter set per component (the cells' phase offset,
torque sign and phenotype parameters; the mechanics' scenario keys) and the scenario's own text.
Written with pyssp-standard and checked against the SSP schemas; written to a temporary file and
renamed, so a package that is there is complete.

What an SSP cannot say is carried or refused, never dropped: every key travels in the package's
copy of the mechanics FMU, in its resources (``resources/scenario.json``: events, the controller and
the environment act inside the mechanics FMU, so they take effect in any master); no parameter is a
String (a master may drop those: OMSimulator applies Boolean, Integer and Real values only); the
master algorithm is the importing tool's (noted); a grid O2 field, a model-exchange cell FMU, unit
conversions on the exchanged values, a cell FMU without a gain input and
``cell.torque_from_tension`` (the orchestrator multiplies that torque by the gain) are refused with
the key named (``export_problems``).

``check_ssp`` reads a package back: no entry outside it, the schemas, every component's FMU present
and inside the package, one component per name, every connector and parameter a variable of its FMU
with the right causality and type, one connection into each input and none left unconnected,
parameters typed, finite, in range and accepted by their FMUs, the packed scenario valid, a positive
step and stop time, FMI versions the named master imports. One clear ``FmuError`` for each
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
from ..fmi.build import BUILD_DIR, fmu_file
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
    cannot express itself (carried in the mechanics FMU's resources/scenario.json)."""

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


def python_controller_problems(scenario: Scenario, why: str) -> list[str]:
    """A user's Python controller class (a file, or a module of this machine) cannot travel into an
    exported FMU or package: the key, and ``why``."""
    c = scenario.settings.controller
    if c.law != "python":
        return []
    return [f"{scenario.path}: controller.python: {c.python} cannot be exported: {why}; use a built-in law"]


def pacing_problems(scenario: Scenario, why: str) -> list[str]:
    """The master's pacing (controller.pacing) lives in the orchestrator (cosim.pacing): it cannot be exported."""
    if not scenario.settings.controller.pacing:
        return []
    return [f"{scenario.path}: controller.pacing: true cannot be exported: {why}; set it to false"]


CONTROLLER = "controller"  # the component of a controller FMU (controller.law = "fmu")


def controller_fmu_problems_in_package(scenario: Scenario) -> list[str]:
    """What keeps a controller FMU from being a component of its own in the package: sensors other than
    the anterior legs (the mechanics FMU outputs O2_L and O2_R only), the cells' own hypoxia (the mechanics
    FMU applies it to its own gains, which the cells then do not take), an events switch of the law."""
    c, where = scenario.settings.controller, str(scenario.path)
    out = []
    if c.sensors_m:  # the mechanics FMU outputs two O2 samples, O2_L and O2_R
        out.append(
            f"{where}: controller.sensors_m: the package's mechanics FMU outputs the O2 at the anterior legs "
            "(O2_L, O2_R) only; leave sensors_m empty to export"
        )
    if c.law != "fmu":
        return out
    if scenario.cell.hypoxia_force_drop > 0:
        out.append(
            f"{where}: cell.hypoxia_force_drop: with a controller FMU the cells take its gains, without the cells' "
            "own hypoxia (applied in the mechanics FMU); set it to 0 to export"
        )
    if any(ev.set.startswith("controller.") for ev in scenario.settings.events):
        out.append(f"{where}: events: an event that sets a controller key cannot reach a controller FMU in a package")
    return out


def _mechanics_settings(scenario: Scenario):
    """The settings the package's mechanics FMU runs: the scenario's, its own steering off where a controller
    FMU is a component of its own (its gains then go to the cells; the mechanics still outputs O2_L, O2_R)."""
    settings = scenario.settings
    if settings.controller.law != "fmu":
        return settings
    off = settings.controller.model_copy(update={"enabled": False, "law": "difference", "fmu": "", "parameters": {}})
    return settings.model_copy(update={"controller": off})


def export_problems(scenario: Scenario) -> list[str]:
    """Why the scenario cannot become an SSP package, each naming its key (empty: it can)."""
    where = str(scenario.path)
    cell = scenario.cell
    problems = grid_problems(scenario, "the mechanics FMU reads no file from the package")
    problems += python_controller_problems(scenario, "the package's mechanics FMU carries no Python code of the user's")
    problems += controller_fmu_problems_in_package(scenario)
    problems += pacing_problems(scenario, "the stimuli are fired by this tool's orchestrator, which no package holds")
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
            f"events: {len(scenario.settings.events)} event(s) carried in the mechanics FMU's scenario; it "
            "applies them (they change only its controller and O2 field)"
        )
    notes.append("output.*: carried in the mechanics FMU's scenario; what a tool records is its own choice")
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


def export_ssp(
    scenario: Scenario, out: Path, build_dir: Path = BUILD_DIR, overwrite: bool = False, fmi_version: int = 2
) -> Export:
    """Write ``scenario`` as an SSP package at ``out`` (a file already there only with ``overwrite``), with
    the mechanics FMU of FMI ``fmi_version`` (2 or 3; the cells are the scenario's FMUs).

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
    if fmi_version not in (2, 3):
        raise FmuError(f"fmi_version {fmi_version!r}: the mechanics FMU is FMI 2 or 3")
    mech_fmu = mechanics_fmu_path(build_dir, fmi_version)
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
    ctl = scenario.settings.controller
    ctl_fmu = fmu_file(ctl.fmu) if ctl.law == "fmu" else None
    names = _resource_names(list(fmus.values()) + [mech_fmu] + ([ctl_fmu] if ctl_fmu else []))
    mech_settings = _mechanics_settings(scenario)

    with tempfile.TemporaryDirectory(prefix="biobot_ssp_", dir=out.parent) as tmp:
        root = Path(tmp) / "pkg"
        res = root / "resources"
        res.mkdir(parents=True)
        settings_json = json.dumps(mech_settings.model_dump(mode="json"))
        for p, name in names.items():
            if p == mech_fmu:  # the package's own copy, the scenario in its resources
                _with_packed_scenario(p, res / name, settings_json)
            else:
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
                    (CONTROLLER if ctl_fmu else MECHANICS, f"gain_{side}", jid, inputs["gain"]),
                    (jid, torque, MECHANICS, f"{jid}_tau_Nm"),
                ]
        if ctl_fmu is not None:  # the controller FMU: the anterior legs' O2 in, the arms' gains out
            from ..controllers.fmu import OUTPUTS, input_names, shared_parameters

            comp = Component()
            comp.name, comp.component_type, comp.source = CONTROLLER, FMU_TYPE, f"resources/{names[ctl_fmu]}"
            comp.connectors = [_connector(n, "input") for n in input_names(0)] + [
                _connector(n, "output") for n in OUTPUTS
            ]
            _ssv(res / f"{CONTROLLER}.ssv", CONTROLLER, {**shared_parameters(ctl), **ctl.parameters})
            comp.parameter_bindings = [ParameterBinding(source=f"resources/{CONTROLLER}.ssv")]
            system.elements.append(comp)
            connections += [(MECHANICS, n, CONTROLLER, n) for n in input_names(0)]
        mech = Component()
        mech.name, mech.component_type, mech.source = MECHANICS, FMU_TYPE, f"resources/{names[mech_fmu]}"
        outputs = sorted({c[1] for c in connections if c[0] == MECHANICS})
        mech.connectors = [_connector(f"{j}_tau_Nm", "input") for j in JOINT_IDS] + [
            _connector(n, "output") for n in outputs
        ]
        # no String parameter: a master may drop them (OMSimulator applies Boolean, Integer and Real only);
        # the whole scenario is in the mechanics FMU's resources, the typed keys say it again
        mech_values: dict[str, object] = {}
        for name, kind in scalar_keys().items():
            section, key = name.split(".", 1)
            if kind is not str:
                mech_values[name] = getattr(getattr(mech_settings, section), key)
        for k, jid in enumerate(JOINT_IDS):
            mech_values[f"{jid}_moment_arm_m"] = float(moment_arm[k])
            mech_values[f"{jid}_torque_scale"] = float(torque_scale[k])
        _ssv(res / f"{MECHANICS}.ssv", MECHANICS, mech_values)
        mech.parameter_bindings = [ParameterBinding(source=f"resources/{MECHANICS}.ssv")]
        system.elements.append(mech)
        system.annotations.add_annotation(_oms_step_annotation(Annotation, scenario.simulation.dt_comm_s))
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
    comps = {j: fmus[j] for j in JOINT_IDS} | {MECHANICS: mech_fmu} | ({CONTROLLER: ctl_fmu} if ctl_fmu else {})
    return Export(
        out,
        comps,
        _notes(scenario),
        len(connections),
        [float(x) for x in torque_scale],
        [torque_outputs[j] for j in JOINT_IDS],
    )


def _with_packed_scenario(fmu: Path, out: Path, settings_json: str) -> None:
    """A copy of the mechanics FMU ``fmu`` at ``out`` with the scenario's settings in its resources
    (``mechanics_slave.PACKED_SCENARIO``), where the FMU reads them when no master sets ``scenario_json``."""
    from .mechanics_slave import PACKED_SCENARIO

    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename != f"resources/{PACKED_SCENARIO}":
                dst.writestr(item, src.read(item))
        dst.writestr(f"resources/{PACKED_SCENARIO}", settings_json)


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


OMS_NAMESPACE = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"


def _oms_step_annotation(Annotation, step_s: float):
    """The communication step where OMSimulator reads it: its vendor annotation of the system, a fixed-step
    master algorithm ("oms-ma"). OMSimulator reads no osp:FixedStepAlgorithm, and without this it steps
    1 ms (the mechanics then refuses the step and OMSimulator stops at 0.001 s, saying only 'info')."""
    from lxml import etree as ET

    elem = ET.Element("{http://ssp-standard.org/SSP1/SystemStructureCommon}Annotation", type="org.openmodelica")
    oms = ET.SubElement(elem, f"{{{OMS_NAMESPACE}}}Annotations", nsmap={"oms": OMS_NAMESPACE})
    info = ET.SubElement(oms, f"{{{OMS_NAMESPACE}}}SimulationInformation")
    ET.SubElement(info, f"{{{OMS_NAMESPACE}}}FixedStepMaster", description="oms-ma", stepSize=repr(step_s))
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
            raise FmuError(
                f"{path}: component {comp.name}: {comp.source} is FMI {md.fmiVersion}, which {master} does not "
                f"import (FMI {' and '.join(v + '.0' for v in MASTERS[master])} only): export it with FMI 2.0 "
                "cell FMUs (builtin:<Model>)"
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

    from ..cosim.scenario import describe_problem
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
