"""The scenario as an SSP package (System Structure and Parameterization 1.0).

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
master algorithm is the importing tool's (noted); what cannot travel is refused with the key named
(``ssp_problems.export_problems``). ``ssp_check.check_ssp`` reads a package back.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..cells.interface import bind
from ..cosim.coupling import CellBank, description_start, joint_start_values
from ..cosim.scenario import Scenario
from ..errors import FmuError, OutputError, ScenarioError
from ..fmi.build import BUILD_DIR, fmu_file
from ..mechanics.robot import JOINT_IDS, JOINT_NAMES, SIDES
from ..paths import ensure_writable_file, refuse_to_replace
from .build import mechanics_fmu_path
from .mechanics_model import scalar_keys
from .ssp_check import SSD_NAME, _check_schemas
from .ssp_problems import export_problems, stop_at_target_note

MECHANICS = "mechanics"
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


CONTROLLER = "controller"  # the component of a controller FMU (controller.law = "fmu")


def _mechanics_settings(scenario: Scenario):
    """The settings the package's mechanics FMU runs: the scenario's, its own steering off where a controller
    FMU is a component of its own (its gains then go to the cells; the mechanics still outputs O2_L, O2_R)."""
    settings = scenario.settings
    if settings.controller.law != "fmu":
        return settings
    off = settings.controller.model_copy(update={"enabled": False, "law": "difference", "fmu": "", "parameters": {}})
    return settings.model_copy(update={"controller": off})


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
    notes += stop_at_target_note(scenario, "an SSP")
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
                values = joint_start_values(scenario, side, i, binding, description_start(fmus[jid]))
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
