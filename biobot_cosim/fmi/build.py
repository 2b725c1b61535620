"""Builds the project's cell-model FMUs from their sources (``fmus/``, package data).

Owns code generation (the value-reference header and the FMI 2.0 / 3.0 model descriptions,
all from one ``variables.toml`` per model), the CMake build with the machine's compiler, the
zipping into ``<build>/fmi{2,3}/<Model>.fmu`` and the names scenarios use for them
(``builtin:LandCardiomyocyte``). The same CMake run compiles the importer's batch-exchange helper
(``native/``) into ``<build>/native/``. It does not load or run FMUs.
"""

from __future__ import annotations

import hashlib
import platform
import shutil
import subprocess
import sys
import tomllib
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import FmuError
from ..paths import FMU_BUILD_DIR, FMU_SOURCES, make_output_dir, native_library
from .units import UNITS


def quoteattr(text: str) -> str:
    """An XML attribute value, quoted (xml.sax.saxutils' is imported only here: it pulls in urllib,
    http and ssl, about 10 ms of every start-up)."""
    from xml.sax.saxutils import quoteattr as quote

    return quote(text)


BUILD_DIR = FMU_BUILD_DIR
NATIVE_SOURCES = Path(__file__).resolve().parent / "native"
MODELS = ("LandCardiomyocyte", "HillTwitch")  # the cell models
CONTROLLER_MODELS = ("DifferenceController",)  # the controller FMUs (docs/controller-interface.md)
PROJECT_MODELS = MODELS + CONTROLLER_MODELS
FMI_VERSIONS = (2, 3)
INTEGER_VR_BASE = 1000
BUILTIN_PREFIX = "builtin:"

KINDS = ("independent", "parameter", "input", "output", "state")
# generated, one per state: der(x), read by model-exchange importers
ALL_KINDS = KINDS + ("derivative",)


@dataclass(frozen=True)
class Variable:
    name: str
    kind: str
    type: str
    vr: int
    unit: str
    description: str
    start: float | int | None
    min: float | None
    max: float | None
    derivative_of: str | None = None


@dataclass(frozen=True)
class ModelTable:
    identifier: str
    description: str
    version: str
    variables: tuple[Variable, ...]
    token: str


def source_digest(model: str, sources: Path = FMU_SOURCES, model_dir: Path | None = None) -> str:
    """SHA-256 over the model's and the framework's sources: changes when the binary would.
    ``model_dir``: the model's folder where it is not ``sources / model`` (an imported model)."""
    h = hashlib.sha256()
    files = sorted((model_dir or sources / model).glob("*")) + sorted((sources / "framework").glob("*"))
    for f in files:
        if f.is_file():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def load_table(model: str, sources: Path = FMU_SOURCES, model_dir: Path | None = None) -> ModelTable:
    """Read ``fmus/<model>/variables.toml`` (or ``model_dir/variables.toml``) and assign value references."""
    path = (model_dir or sources / model) / "variables.toml"
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise FmuError(f"{path}: cannot read the variable table: {exc}") from exc
    problems = []
    variables = []
    n_real = n_int = 0
    for k, v in enumerate(data.get("variable", [])):
        kind = v.get("kind")
        vtype = v.get("type", "real")
        if kind not in KINDS:
            problems.append(f"variable[{k}] ({v.get('name')}): kind {kind!r} is not one of {KINDS}")
            continue
        if v.get("unit", "1") not in UNITS:
            problems.append(
                f"variable[{k}] ({v.get('name')}): unit {v.get('unit')!r} is not in biobot_cosim.fmi.units.UNITS"
            )
        if vtype == "real":
            vr, n_real = n_real, n_real + 1
        elif vtype == "integer":
            vr, n_int = INTEGER_VR_BASE + n_int, n_int + 1
        else:
            problems.append(f"variable[{k}] ({v.get('name')}): type {vtype!r} is not real or integer")
            continue
        if kind in ("parameter", "input", "state") and "start" not in v:
            problems.append(f"variable[{k}] ({v.get('name')}): a {kind} needs a start value")
        variables.append(
            Variable(
                v["name"],
                kind,
                vtype,
                vr,
                v.get("unit", "1"),
                v.get("description", ""),
                v.get("start"),
                v.get("min"),
                v.get("max"),
            )
        )
    if problems:
        raise FmuError(f"{path}: invalid variable table", problems)
    for v in [v for v in variables if v.kind == "state"]:
        if v.type != "real":
            raise FmuError(f"{path}: state {v.name} must be real")
        variables.append(
            Variable(
                f"der({v.name})",
                "derivative",
                "real",
                n_real,
                "",
                f"Time derivative of {v.name}",
                None,
                None,
                None,
                derivative_of=v.name,
            )
        )
        n_real += 1
    digest = source_digest(model, sources, model_dir)
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"biobot-cosim/{model}/{digest}")) + "}"
    m = data["model"]
    return ModelTable(m["identifier"], m.get("description", ""), m.get("version", "0"), tuple(variables), token)


def _c_double(x: float) -> str:
    return repr(float(x))


def render_header(table: ModelTable) -> str:
    """The generated ``model_variables.h``: value references, names, kinds, start values."""
    reals = [v for v in table.variables if v.type == "real"]
    ints = [v for v in table.variables if v.type == "integer"]
    kind_c = {k: f"KIND_{k.upper()}" for k in ALL_KINDS}
    states = [v for v in reals if v.kind == "state"]
    derivatives = [v for v in reals if v.kind == "derivative"]
    lines = [
        "/* Generated by biobot_cosim/fmi/build.py from variables.toml; do not edit. */",
        "#ifndef MODEL_VARIABLES_H",
        "#define MODEL_VARIABLES_H",
        "#include <stdint.h>",
        f'#define MODEL_IDENTIFIER "{table.identifier}"',
        f'#define INSTANTIATION_TOKEN "{table.token}"',
        f"#define N_REALS {len(reals)}",
        f"#define N_INTEGERS {len(ints)}",
        f"#define INTEGER_VR_BASE {INTEGER_VR_BASE}",
        f"#define N_STATES {len(states)}",
        "enum { " + ", ".join(f"{kind_c[k]} = {i}" for i, k in enumerate(ALL_KINDS)) + " };",
        "enum {",
    ]
    lines += [f"    VR_{v.name} = {v.vr}," for v in table.variables if v.kind != "derivative"]
    lines += [
        "};",
        "/* continuous states and their derivatives, in the same order */",
        "static const unsigned int STATE_VR[N_STATES > 0 ? N_STATES : 1] = {"
        + (", ".join(str(v.vr) for v in states) or "0")
        + "};",
        "static const unsigned int DERIVATIVE_VR[N_STATES > 0 ? N_STATES : 1] = {"
        + (", ".join(str(v.vr) for v in derivatives) or "0")
        + "};",
    ]
    lines += ["static const double REAL_START[N_REALS] = {"]
    lines += [f"    {_c_double(v.start if v.start is not None else 0.0)}, /* {v.name} */" for v in reals]
    lines += ["};", "static const char *const REAL_NAMES[N_REALS] = {"]
    lines += [f'    "{v.name}",' for v in reals]
    lines += ["};", "static const unsigned char REAL_KIND[N_REALS] = {"]
    lines += [f"    {kind_c[v.kind]}," for v in reals]
    lines += ["};"]
    if ints:
        starts = ", ".join(str(int(v.start)) for v in ints)
        names = ", ".join(f'"{v.name}"' for v in ints)
        kinds = ", ".join(kind_c[v.kind] for v in ints)
        lines += [
            f"static const int32_t INTEGER_START[N_INTEGERS] = {{{starts}}};",
            f"static const char *const INTEGER_NAMES[N_INTEGERS] = {{{names}}};",
            f"static const unsigned char INTEGER_KIND[N_INTEGERS] = {{{kinds}}};",
        ]
    else:
        lines += [
            'static const char *const INTEGER_NAMES[1] = {""};',
            "static const unsigned char INTEGER_KIND[1] = {0};",
        ]
    lines += ["#endif", ""]
    return "\n".join(lines)


def _unit_definitions(table: ModelTable) -> list[str]:
    out = ["  <UnitDefinitions>"]
    for unit in sorted({v.unit for v in table.variables if v.type == "real" and v.unit}):
        exps, factor = UNITS[unit]
        attrs = " ".join(f'{k}="{e}"' for k, e in exps.items())
        if factor != 1.0:
            attrs += f' factor="{factor!r}"'
        out.append(f'    <Unit name="{unit}"><BaseUnit {attrs.strip()}/></Unit>')
    out.append("  </UnitDefinitions>")
    return out


_CAUSALITY = {
    "independent": "independent",
    "parameter": "parameter",
    "input": "input",
    "output": "output",
    "state": "local",
    "derivative": "local",
}
_VARIABILITY = {
    "independent": "continuous",
    "parameter": "fixed",
    "input": "continuous",
    "output": "continuous",
    "state": "continuous",
    "derivative": "continuous",
}
_INITIAL = {"parameter": "exact", "output": "calculated", "state": "exact", "derivative": "calculated"}


def _common_attrs(v: Variable) -> str:
    attrs = (
        f'name="{v.name}" valueReference="{v.vr}" causality="{_CAUSALITY[v.kind]}" variability="{_VARIABILITY[v.kind]}"'
    )
    if v.kind in _INITIAL:
        attrs += f' initial="{_INITIAL[v.kind]}"'
    return attrs + f" description={quoteattr(v.description)}"


def _type_attrs(v: Variable, with_unit: bool) -> str:
    attrs = ""
    if with_unit and v.type == "real" and v.unit:
        attrs += f' unit="{v.unit}"'
    for key in ("min", "max"):
        if getattr(v, key) is not None:
            attrs += f' {key}="{getattr(v, key)}"'
    if v.start is not None and v.kind not in ("output", "independent", "derivative"):
        attrs += f' start="{v.start!r}"' if v.type == "real" else f' start="{int(v.start)}"'
    return attrs


def render_fmi2(table: ModelTable) -> str:
    """The FMI 2.0 model description: co-simulation and model exchange."""
    head = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{table.identifier}" guid="{table.token}"'
        f' description={quoteattr(table.description)} version="{table.version}" generationTool="biobot-cosim"'
        ' variableNamingConvention="structured" numberOfEventIndicators="0">',
        f'  <ModelExchange modelIdentifier="{table.identifier}" canGetAndSetFMUstate="true"'
        ' canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"/>',
        f'  <CoSimulation modelIdentifier="{table.identifier}" canHandleVariableCommunicationStepSize="true"'
        ' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"/>',
    ]
    body = _unit_definitions(table)
    body.append('  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.001"/>')
    body.append("  <ModelVariables>")
    # FMI 2.0 makes the independent variable optional; FMI Library (in libcosim) wrongly asks for a
    # start value on it and logs an error for every load, so the FMI 2.0 description leaves it out
    listed = [v for v in table.variables if v.kind != "independent"]
    index = {v.name: i for i, v in enumerate(listed, start=1)}
    for i, v in enumerate(listed, start=1):
        elem = "Real" if v.type == "real" else "Integer"
        der = f' derivative="{index[v.derivative_of]}"' if v.derivative_of else ""
        body.append(
            f"    <!-- {i} --><ScalarVariable {_common_attrs(v)}><{elem}{_type_attrs(v, True)}{der}/></ScalarVariable>"
        )
    body.append("  </ModelVariables>")
    outputs = [index[v.name] for v in listed if v.kind == "output"]
    derivatives = [index[v.name] for v in listed if v.kind == "derivative"]
    body.append("  <ModelStructure>")
    # each list only where it has an entry: FMI 2.0's schema refuses an empty one (a model without states
    # has no <Derivatives>)
    for element, indices in (
        ("Outputs", outputs),
        ("Derivatives", derivatives),
        ("InitialUnknowns", sorted(outputs + derivatives)),
    ):
        if indices:
            body += [f"    <{element}>", *(f'      <Unknown index="{i}"/>' for i in indices), f"    </{element}>"]
    body += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(head + body)


def render_fmi3(table: ModelTable) -> str:
    """The FMI 3.0 model description: co-simulation and model exchange."""
    head = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{table.identifier}" instantiationToken="{table.token}"'
        f' description={quoteattr(table.description)} version="{table.version}" generationTool="biobot-cosim"'
        ' variableNamingConvention="structured">',
        f'  <ModelExchange modelIdentifier="{table.identifier}" canGetAndSetFMUState="true"'
        ' canSerializeFMUState="true"/>',
        f'  <CoSimulation modelIdentifier="{table.identifier}" canHandleVariableCommunicationStepSize="true"'
        ' canGetAndSetFMUState="true" canSerializeFMUState="true" hasEventMode="false"'
        ' providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>',
    ]
    body = _unit_definitions(table)
    body.append('  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.001"/>')
    body.append("  <ModelVariables>")
    vr_of = {v.name: v.vr for v in table.variables}
    for v in table.variables:
        elem = "Float64" if v.type == "real" else "Int32"
        der = f' derivative="{vr_of[v.derivative_of]}"' if v.derivative_of else ""
        body.append(f"    <{elem} {_common_attrs(v)}{_type_attrs(v, True)}{der}/>")
    body.append("  </ModelVariables>")
    outputs = [v.vr for v in table.variables if v.kind == "output"]
    derivatives = [v.vr for v in table.variables if v.kind == "derivative"]
    body.append("  <ModelStructure>")
    body += [f'    <Output valueReference="{vr}"/>' for vr in outputs]
    body += [f'    <ContinuousStateDerivative valueReference="{vr}"/>' for vr in derivatives]
    body += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in outputs + derivatives]
    body += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(head + body)


def fmi_headers_dir() -> Path:
    """The FMI 2.0/3.0 C headers that fmpy ships."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi3Functions.h").exists():
        raise FmuError(f"fmpy's FMI headers are missing in {path}; reinstall fmpy")
    return path


def _binary_platform(version: int) -> str:
    machine = platform.machine().lower()
    if sys.platform.startswith("linux"):
        if version == 2:
            return "linux64" if machine in ("x86_64", "amd64", "aarch64") else "linux32"
        return {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine) + "-linux"
    if sys.platform == "darwin":
        return "darwin64" if version == 2 else ("aarch64-darwin" if machine == "arm64" else "x86_64-darwin")
    raise FmuError(f"building FMUs on {sys.platform} is not supported yet")


def fmu_path(model: str, version: int, build_dir: Path = BUILD_DIR) -> Path:
    """Where ``build`` puts the FMU of ``model`` for FMI ``version``."""
    return build_dir / f"fmi{version}" / f"{model}.fmu"


def is_builtin(reference: str) -> bool:
    """True for a scenario's name of a project FMU: ``builtin:<Model>`` or ``builtin:fmi3/<Model>``."""
    return reference.startswith(BUILTIN_PREFIX)


def builtin_fmu(reference: str, build_dir: Path = BUILD_DIR) -> Path:
    """The built FMU that ``builtin:<Model>`` (FMI 2.0) or ``builtin:fmi<2|3>/<Model>`` names.

    Raises:
        FmuError: the model is not one of ``PROJECT_MODELS``, or the FMI version is not 2 or 3.
    """
    name = reference[len(BUILTIN_PREFIX) :]
    version_part, _, model = name.rpartition("/")
    version = {"": 2, "fmi2": 2, "fmi3": 3}.get(version_part)
    if version is None or model not in PROJECT_MODELS:
        raise FmuError(
            f"{reference!r} names no project FMU (known: "
            + ", ".join(f"{BUILTIN_PREFIX}{m}, {BUILTIN_PREFIX}fmi3/{m}" for m in PROJECT_MODELS)
            + ")"
        )
    return fmu_path(model, version, build_dir)


def fmu_file(reference: str | Path) -> Path:
    """The FMU file a reference names, as a scenario's ``cell.fmu`` takes it: a ``builtin:`` name (the
    project's built FMU, ``builtin_fmu``) or a path.

    Raises:
        FmuError: a ``builtin:`` name of no project FMU.
    """
    reference = str(reference)
    return builtin_fmu(reference) if is_builtin(reference) else Path(reference)


def _run(cmd: list[str], log: Path) -> None:
    with log.open("a") as fh:
        fh.write("$ " + " ".join(cmd) + "\n")
        fh.flush()
        result = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT)
    if result.returncode != 0:
        raise FmuError(
            f"FMU build failed: {' '.join(cmd[:2])} exited with {result.returncode}; see {log}:\n"
            + "\n".join(log.read_text().splitlines()[-30:])
        )


def _forget_moved_cache(cmake_dir: Path, sources: Path) -> None:
    """Remove CMake's cache where it belongs to another folder (a build folder copied or moved with its
    checkout, or sources that moved): CMake refuses such a cache, and a fresh configure is cheap."""
    cache = cmake_dir / "CMakeCache.txt"
    if not cache.is_file():
        return
    found = {}
    for line in cache.read_text(errors="replace").splitlines():
        for key in ("CMAKE_CACHEFILE_DIR", "CMAKE_HOME_DIRECTORY"):
            if line.startswith(f"{key}:"):
                found[key] = line.split("=", 1)[-1].strip()
    try:
        same = (
            Path(found.get("CMAKE_CACHEFILE_DIR", cmake_dir)).resolve() == cmake_dir.resolve()
            and Path(found.get("CMAKE_HOME_DIRECTORY", sources)).resolve() == sources.resolve()
        )
    except OSError:
        same = False
    if not same:
        cache.unlink()
        shutil.rmtree(cmake_dir / "CMakeFiles", ignore_errors=True)


def _cmake() -> str:
    exe = shutil.which("cmake") or str(Path(sys.executable).parent / "cmake")
    if not Path(exe).exists() and not shutil.which(exe):
        raise FmuError("CMake was not found: install it (`pip install cmake` or the system package)")
    return exe


def build(
    models: tuple[str, ...] = PROJECT_MODELS,
    build_dir: Path = BUILD_DIR,
    sources: Path = FMU_SOURCES,
    model_dirs: dict[str, Path] | None = None,
) -> dict[tuple[str, int], Path]:
    """Generate, compile and zip the FMUs of ``models`` for FMI 2.0 and 3.0.

    Args:
        models: model folders under ``sources``.
        build_dir: output folder (git-ignored); FMUs land in ``build_dir/fmi{2,3}/``.
        sources: the folder with ``CMakeLists.txt``, ``framework/`` and the models (default ``fmus/``;
            tests build modified copies elsewhere).
        model_dirs: model -> its folder, for models that live outside ``sources`` (the imported ones,
            ``cells/importer/``); built with the framework of ``sources``.

    Returns:
        ``{(model, fmi_version): path_to_fmu}``.

    Raises:
        FmuError: a table is invalid or the compiler or CMake failed (the log is quoted).
        OutputError: ``build_dir`` cannot be written.
    """
    build_dir = make_output_dir(build_dir, "build folder")  # checked before any work
    gen_dir = build_dir / "generated"
    cmake_dir = build_dir / "cmake"
    gen_dir.mkdir(parents=True, exist_ok=True)
    cmake_dir.mkdir(parents=True, exist_ok=True)
    log = build_dir / "build.log"
    log.write_text("")
    tables = {}
    model_dirs = {m: Path(d).resolve() for m, d in (model_dirs or {}).items()}
    for model in models:
        table = load_table(model, sources, model_dirs.get(model))
        tables[model] = table
        out = gen_dir / model
        out.mkdir(exist_ok=True)
        _write_if_changed(out / "model_variables.h", render_header(table))
        _write_if_changed(out / "fmi2" / "modelDescription.xml", render_fmi2(table))
        _write_if_changed(out / "fmi3" / "modelDescription.xml", render_fmi3(table))
    _forget_moved_cache(cmake_dir, Path(sources))
    cmake = _cmake()
    # the importer's helper comes with the project's own models (not with imported ones, nor with test copies)
    native = str(NATIVE_SOURCES) if Path(sources).resolve() == FMU_SOURCES.resolve() and not model_dirs else ""
    _run(
        [
            cmake,
            "-S",
            str(sources),
            "-B",
            str(cmake_dir),
            f"-DMODELS={';'.join(models)}",
            f"-DGEN_DIR={gen_dir}",
            f"-DFMI_HEADERS_DIR={fmi_headers_dir()}",
            f"-DIMPORTER_SOURCES={native}",
            *(f"-DMODEL_DIR_{m}={d}" for m, d in model_dirs.items()),
            "-DCMAKE_BUILD_TYPE=Release",
        ],
        log,
    )
    _run([cmake, "--build", str(cmake_dir), "--parallel", "2"], log)
    results = {}
    for model in tables:
        for version in FMI_VERSIONS:
            lib = cmake_dir / f"fmi{version}" / model / f"{model}{'.dylib' if sys.platform == 'darwin' else '.so'}"
            target = fmu_path(model, version, build_dir)
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_suffix(".fmu.tmp")
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.write(gen_dir / model / f"fmi{version}" / "modelDescription.xml", "modelDescription.xml")
                z.write(lib, f"binaries/{_binary_platform(version)}/{lib.name}")
                readme = model_dirs.get(model, sources / model) / "README.md"
                if readme.exists():
                    z.write(readme, "documentation/README.md")
            tmp.replace(target)  # never leave a half-written FMU behind
            results[(model, version)] = target
    if native:
        lib = cmake_dir / "native" / native_library("batch_exchange").name
        target = native_library("batch_exchange", build_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(".tmp")
        shutil.copyfile(lib, tmp)
        tmp.replace(target)  # a running process keeps the old library's inode
    return results


def _write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
