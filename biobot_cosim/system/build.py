"""Builds the mechanics FMU (pythonfmu, FMI 2.0) into the FMU build folder, beside the cell FMUs.

The FMU holds a two-line script that imports ``mechanics_fmu.BiobotMechanics`` from the installed
package, so it is rebuilt only when what its model description comes from changes: the FMU
module, the model it wraps, the scenario schema's keys and the pythonfmu version (a digest of
them is kept beside the FMU, as the C build keys its FMUs by their sources). Building takes a
second or two (pythonfmu copies a prebuilt binary and writes the description).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import tempfile
import zipfile
from pathlib import Path

from ..errors import FmuError
from ..fmi.build import BUILD_DIR, fmu_path
from ..paths import make_output_dir

MECHANICS_MODEL = "BiobotMechanics"
_SOURCES = (
    "mechanics_fmu.py",
    "mechanics_fmu3.py",
    "mechanics_slave.py",
    "mechanics_model.py",
    "wrapper_safety.py",
    "build.py",
)
# The first lines of every pythonfmu script the project writes. pythonfmu 0.7's binary runs the script
# again for each instance, in the module's namespace, and then releases that namespace once: a
# reference it never took (PyModule_GetDict's is borrowed). A second instance in one process found the
# namespace freed ("module has no attribute 'BiobotRobot'"), and a process could abort at exit (status
# 134). One reference taken in each of those runs keeps the namespace alive (one is left over: the
# module's, which lives as long as the process anyway).
SLAVE_PRELUDE = """import ctypes as _ctypes

_ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))  # pythonfmu releases it once per instance
"""

_SCRIPT = (
    '''"""The biobot-cosim mechanics FMU: the class lives in the installed package (pip install biobot-cosim)."""

'''
    + SLAVE_PRELUDE
    + """
from biobot_cosim.system.mechanics_fmu import BiobotMechanics  # noqa: F401
"""
)


def outputs_without_feedthrough(root) -> None:
    """Mark every output in the model description ``root`` (an ElementTree element, FMI 2.0 or 3.0) as
    depending on no input (``dependencies=""``), during the run and at initialisation: what the Python
    FMUs' outputs are (the mechanics' and the robot's come from their state after the last step, or the
    start state; an input counts from the next step on). A master then sees no algebraic loop through
    them (pythonfmu writes no dependencies: all inputs)."""
    from xml.etree.ElementTree import SubElement

    structure = root.find("ModelStructure")
    if structure is None:
        return
    outputs = structure.findall("Outputs/Unknown")
    if outputs and structure.find("InitialUnknowns") is None:  # FMI 2.0: pythonfmu lists none
        # at initialisation too the outputs follow from the parameters and the start state alone (without
        # this list a master assumes they depend on every input there: OMSimulator saw a loop of 32)
        initial = SubElement(structure, "InitialUnknowns")
        for unknown in outputs:
            SubElement(initial, "Unknown", attrib={"index": unknown.get("index")})
    output_refs = {u.get("valueReference") for u in structure.findall("Output")}
    for unknown in [
        *outputs,
        *structure.findall("InitialUnknowns/Unknown"),
        *structure.findall("Output"),
        *(u for u in structure.findall("InitialUnknown") if u.get("valueReference") in output_refs),
    ]:
        unknown.set("dependencies", "")


def refuse_start_time(start_time: float, model: str) -> str | None:
    """Why a Python FMU cannot start at ``start_time`` (None: at 0, or within rounding of it): its scenario's
    times (events, controller.t_enable_s, the cells' phase offsets) count from 0."""
    if abs(start_time) <= 1e-12:
        return None
    return (
        f"tStart = {start_time!r} s: {model} starts at t = 0 s (the scenario's events, controller.t_enable_s and "
        "the cells' phases count from 0); start the master at 0, or shift the outer model's time"
    )


def mechanics_fmu_path(build_dir: Path = BUILD_DIR, version: int = 2) -> Path:
    """Where ``build_mechanics_fmu`` puts the FMU (``<build>/fmi{2,3}/BiobotMechanics.fmu``)."""
    return fmu_path(MECHANICS_MODEL, version, build_dir)


def _digest(version: int) -> str:
    from ..cosim.schema import ScenarioSettings

    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    h.update(json.dumps(ScenarioSettings().model_dump(mode="json"), sort_keys=True).encode())
    h.update(_wrapper(version).__version__.encode())
    h.update(_script(version).encode())
    h.update(b"script names: BiobotMechanics.py, BiobotMechanics_fmi3.py")
    return h.hexdigest()


def _wrapper(version: int):
    if version == 3:
        import pythonfmu3

        return pythonfmu3
    import pythonfmu

    return pythonfmu


_SCRIPT3 = (
    '''"""The biobot-cosim mechanics FMU (FMI 3.0): the class lives in the installed package."""

'''
    + SLAVE_PRELUDE
    + """
from pythonfmu3 import Fmi3Slave

from biobot_cosim.system.mechanics_fmu3 import BiobotMechanics as _Mechanics


class BiobotMechanics(_Mechanics, Fmi3Slave):  # pythonfmu3 finds the class by this line
    pass
"""
)


def _script(version: int) -> str:
    return _SCRIPT3 if version == 3 else _SCRIPT


def pythonfmu_missing(version: int = 2) -> str | None:
    """Why the mechanics FMU for FMI ``version`` cannot be built here (its wrapper is not installed), or None."""
    try:
        _wrapper(version)
    except ImportError:
        name = "pythonfmu3" if version == 3 else "pythonfmu"
        return f"{name} is not installed (pip install {name}, or the dev extras)"
    return None


def build_mechanics_fmu(build_dir: Path = BUILD_DIR, force: bool = False, version: int = 2) -> Path:
    """The mechanics FMU for FMI ``version`` (2: pythonfmu, 3: pythonfmu3), built unless an up-to-date
    one is there (or ``force``).

    Raises:
        FmuError: the wrapper is missing or the build failed.
        OutputError: ``build_dir`` cannot be written.
    """
    missing = pythonfmu_missing(version)
    if missing:
        raise FmuError(f"the mechanics FMU cannot be built: {missing}")
    builder = _wrapper(version).FmuBuilder
    target = mechanics_fmu_path(make_output_dir(build_dir, "build folder"), version)
    stamp = target.with_suffix(".fmu.digest")
    digest = _digest(version)
    if not force and target.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="biobot_mech_") as tmp:
        # the script's name is the module the FMU's binary imports: one per FMI version, so that both FMUs
        # load in one process (the second would find the first's module under a shared name)
        script = Path(tmp) / f"{MECHANICS_MODEL}{'' if version == 2 else '_fmi3'}.py"
        script.write_text(_script(version))
        out = Path(tmp) / "out"
        out.mkdir()
        options = {"needsExecutionTool": "true"} if version == 2 else {}
        try:
            with wrapper_imports_undone():
                built = builder.build_FMU(script, dest=out, **options)
        except Exception as exc:  # noqa: BLE001 - the wrapper raises what its steps raise; the message says which
            raise FmuError(f"the mechanics FMU (FMI {version}.0) did not build: {type(exc).__name__}: {exc}") from exc
        tmp_target = target.with_name(f".{target.name}.{os.getpid()}.tmp")  # one per process: builds may race
        write_completed_fmu(Path(built), tmp_target)
        tmp_target.replace(target)  # never a half-written FMU
    tmp_stamp = stamp.with_name(f".{stamp.name}.{os.getpid()}.tmp")
    tmp_stamp.write_text(digest + "\n")
    tmp_stamp.replace(stamp)
    return target


@contextlib.contextmanager
def wrapper_imports_undone():
    """Undo what pythonfmu's builders leave in the process: the script imported as a top-level module
    (``BiobotMechanics``, the same name for FMI 2.0 and 3.0) and its temporary folder on sys.path. An
    FMU loaded later in the same process (or a child forked from it) imports its own script by that
    name and would get the stale one."""
    path, modules = list(sys.path), set(sys.modules)
    try:
        yield
    finally:
        sys.path[:] = path
        for name in set(sys.modules) - modules:
            if not name.startswith(("biobot_cosim", "pythonfmu")) and "." not in name:
                del sys.modules[name]


def build_mechanics_fmus(build_dir: Path = BUILD_DIR) -> tuple[dict[int, Path], list[str]]:
    """The mechanics FMUs this machine can build ({FMI version: path}) and why any other was not."""
    built, notes = {}, []
    for version in (2, 3):
        why = pythonfmu_missing(version)
        if why:
            notes.append(f"the FMI {version}.0 mechanics FMU is not built: {why}")
        else:
            built[version] = build_mechanics_fmu(build_dir, version=version)
    return built, notes


def write_completed_fmu(built: Path, target: Path) -> None:
    """Copy the FMU pythonfmu (or pythonfmu3) built to ``target``, its description completed
    (``outputs_without_feedthrough``): pythonfmu lists the outputs but not the initial unknowns FMI 2.0
    asks for (every output calculated at initialisation), which fmpy's validation reports, nor any
    output's dependencies."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(built) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                outputs_without_feedthrough(root)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            dst.writestr(item, data)


def package_version() -> str:
    """biobot-cosim's version (the FMUs' version attribute): the package's one source of it."""
    from ..version import __version__

    return __version__
