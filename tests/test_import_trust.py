"""`biobot-cosim fmu import` (and `fmu build|info|check`) can be trusted with bad input (issue 27): a
name that would replace a folder of the output, a model without states, units defined in terms of
themselves (a segmentation fault in libCellML's validator), names that are no identifiers, folders
made 0700, steps and periods that cannot finish, folders that no import wrote, an output folder in use
and a killed import's leftovers. Each refusal is one ``error:`` line that names the model file and the
option, exit status 2, no traceback, before any work (the build is replaced by a function that fails
the test if called), and what an earlier import wrote stays as it was."""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim.cells import importer
from biobot_cosim.cells.interface import check_fmu
from biobot_cosim.cli import main
from biobot_cosim.errors import FmuError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.description import load_model_description
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import CHECKOUT_DIR, FMU_SOURCES

EP_MODEL = CHECKOUT_DIR / "scenarios" / "cells" / "models" / "beeler_reuter_1977.cellml"

# a contraction model without states: its tension follows the stretch at once
STATELESS = """\
[[model]]
name: stateless

[engine]
time = 0 [ms]
    in [ms]
    bind time

[cell]
lambda = 1
    in [1]
dlambda_dt = 0 [1/ms]
    in [1/ms]
T_active = 2 [kPa] * lambda
    in [kPa]
"""

# one state, no gates, no pacing: the cheapest model to refuse options with
DECAY = """\
[[model]]
name: decay
cell.x = 1

[engine]
time = 0 [ms]
    in [ms]
    bind time

[cell]
dot(x) = -x / 10 [ms]
    in [kPa]
T_active = x
    in [kPa]
lambda = 1
    in [1]
dlambda_dt = 0 [1/ms]
    in [1/ms]
"""

UMASK = 0o027  # neither the 0700 of tempfile.mkdtemp nor the usual 0755: the folders follow the umask


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def _must_not_run(*_args, **_kwargs):
    raise AssertionError("the work started before the input was checked")


def _one_error(capsys, *names: str) -> str:
    """The single ``error:`` line on stderr (no traceback), which names each of ``names``."""
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and len(err.strip().splitlines()) == 1, err
    for name in names:
        assert name in lines[0], lines[0]
    assert "conforms" not in out, out
    return lines[0]


def _digests(folder: Path) -> dict:
    """Every file under ``folder`` but CMake's build and the log: its digest and mode."""
    return {
        str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mode)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "cmake" not in p.relative_to(folder).parts and p.name not in ("build.log", ".import.lock")
    }


@pytest.fixture(scope="module")
def stateless(tmp_path_factory):
    """The model without states imported (pre-pacing asked for) into its own folder under UMASK: the
    earlier import the refusals below must leave as it was."""
    folder = tmp_path_factory.mktemp("trust")
    model = _write(folder, "stateless.mmt", STATELESS)
    old = os.umask(UMASK)
    try:
        result = importer.import_model(model, prepace_beats=2, output_dir=folder / "out")
    finally:
        os.umask(old)
    return result


@pytest.fixture
def guarded(monkeypatch):
    """Neither the FMU build nor CMake may run."""
    monkeypatch.setattr(fmu_build, "build", _must_not_run)
    monkeypatch.setattr(fmu_build, "_run", _must_not_run)


@pytest.fixture
def decay(tmp_path):
    return _write(tmp_path, "decay.mmt", DECAY)


# -- 1. a name that collides with a folder of the output ------------------------------------------------


@pytest.mark.parametrize("name", ["fmi3", "fmi2", "cmake", "generated", "native", "FMI3", "CMake"])
def test_a_name_of_an_output_folder_is_refused_and_the_earlier_fmus_stay(stateless, guarded, capsys, name):
    out = stateless.folder.parent
    before = _digests(out)
    model = _write(out.parent, "m.mmt", DECAY)
    assert main(["fmu", "import", str(model), "--name", name, "-o", str(out)]) == 2
    line = _one_error(capsys, str(model), f"--name {name!r}", f"{name.lower()}/ folder")
    assert "would replace it" in line
    assert _digests(out) == before and stateless.fmus[3].is_file() and stateless.fmus[2].is_file()


def test_a_file_named_after_an_output_folder_is_refused(stateless, guarded, capsys):
    # the default name comes from the file name: fmi3.mmt would have been imported as fmi3/
    model = _write(stateless.folder.parent.parent, "fmi3.mmt", DECAY)
    assert main(["fmu", "import", str(model), "-o", str(stateless.folder.parent)]) == 2
    _one_error(capsys, str(model), "the FMU name 'fmi3' (from the file name)", "give --name")


def test_the_conforms_line_is_printed_only_for_an_fmu_that_is_there(stateless, monkeypatch, capsys, tmp_path):
    # whatever removed it: no "conforms" line for a file that is not there
    gone = importer.ImportResult(
        "X", stateless.folder, {2: tmp_path / "fmi2" / "X.fmu", 3: stateless.fmus[3]}, stateless.roles, [], {}
    )
    monkeypatch.setattr(importer, "import_model", lambda *a, **k: gone)
    assert main(["fmu", "import", "m.mmt", "-o", str(tmp_path)]) == 2
    _one_error(capsys, "m.mmt", "not there", str(tmp_path / "fmi2" / "X.fmu"))


# -- 2. a model without states --------------------------------------------------------------------------


def test_a_model_without_states_becomes_a_working_fmu(stateless):
    # it used to generate C that did not compile (arrays of length 0), then had a constant placeholder state;
    # now it has no state, and its FMI 2.0 model description no empty <Derivatives> (the schema refuses one)
    from fmpy.validation import validate_fmu

    assert check_fmu(stateless.fmus[2], load_binary=True) == [] == check_fmu(stateless.fmus[3], load_binary=True)
    for fmu in stateless.fmus.values():
        md = load_model_description(fmu)
        assert md.derivatives == [] and not [v for v in md.modelVariables if v.causality == "local"], fmu
        assert validate_fmu(str(fmu)) == [], fmu
    assert any("no states: there is nothing to pre-pace" in n for n in stateless.notes)
    for interface in ("co-simulation", "model-exchange"):
        with FmuInstance(stateless.fmus[3], "s", ["lambda", "dlambda_dt"], ["T_active"], interface=interface) as f:
            f.initialize(0.0)
            got = [f.exchange(k * 1e-3, 1e-3, np.array([lam, 0.0]))[0] for k, lam in enumerate((1.0, 1.1, 0.9))]
        assert got == pytest.approx([2.0, 2.2, 1.8], rel=1e-12), interface


# -- 3. units defined in terms of themselves --------------------------------------------------------------

CYCLIC = """\
<?xml version="1.0" encoding="UTF-8"?>
<model xmlns="http://www.cellml.org/cellml/{version}#" name="cyc">
  {units}
  <component name="c">
    {local}
    <variable name="t" units="second"/>
    <variable name="x" units="uM" initial_value="1" {out}/>
    <math xmlns="http://www.w3.org/1998/Math/MathML">
      <apply><eq/><apply><diff/><bvar><ci>t</ci></bvar><ci>x</ci></apply><apply><minus/><ci>x</ci></apply></apply>
    </math>
  </component>
  <component name="d"><variable name="y" units="uM" {into}/></component>
  {connection}
</model>
"""
CONNECTION = {
    "2.0": '<connection component_1="c" component_2="d"><map_variables variable_1="x" variable_2="y"/></connection>',
    "1.x": '<connection><map_components component_1="c" component_2="d"/>'
    '<map_variables variable_1="x" variable_2="y"/></connection>',
}
SELF = '<units name="uM"><unit units="uM"/></units>'
TWO = '<units name="uM"><unit units="nM"/></units><units name="nM"><unit units="uM"/></units>'


def _cyclic(folder, name, version="2.0", units=SELF, local=""):
    """A CellML model whose variables x (of c) and y (of d), of units uM, are connected."""
    if version == "2.0":
        out = into = 'interface="public_and_private"'
    else:
        out, into = 'public_interface="out"', 'public_interface="in"'
    connection = CONNECTION["2.0" if version == "2.0" else "1.x"]
    text = CYCLIC.format(version=version, units=units, local=local, out=out, into=into, connection=connection)
    return _write(folder, name, text)


def test_a_self_referencing_unit_is_one_error_line_not_a_segfault(tmp_path):
    # libCellML's validator recursed through uM -> uM where two variables of that unit are connected:
    # exit 139, no message; the importer reads the units itself first (in a child: were it still to crash)
    model = _cyclic(tmp_path, "selfunit.cellml")
    proc = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "fmu", "import", str(model), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.strip().splitlines() == [
        f"error: {model}: units 'uM': defined in terms of itself (uM -> uM); define it from other units"
    ]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("version", "units", "local", "cycle", "where"),
    [
        ("2.0", TWO, "", "uM -> nM -> uM", ""),
        ("1.0", TWO, "", "uM -> nM -> uM", ""),
        ("1.1", SELF, "", "uM -> uM", ""),
        # CellML 1.x scopes units in a component: its own uM of its own nM, which is of uM again
        ("1.0", "", TWO, "uM -> nM -> uM", " of component 'c'"),
    ],
    ids=["2.0-two", "1.0-two", "1.1-self", "1.0-component"],
)
def test_unit_cycles_are_named_in_every_cellml_version(
    tmp_path, guarded, monkeypatch, capsys, version, units, local, cycle, where
):
    # found before libCellML's validator runs (it would crash this process) and Myokit reads the file
    monkeypatch.setattr(importer.read, "validate_cellml2", _must_not_run)
    model = _cyclic(tmp_path, f"cyc{version}.cellml", version, units, local)
    assert main(["fmu", "import", str(model), "-o", str(tmp_path / "out")]) == 2
    start = cycle.split(" -> ")[0]
    _one_error(capsys, str(model), f"units {start!r}{where}: defined in terms of itself ({cycle})")
    assert not (tmp_path / "out").exists()


def test_units_of_units_without_a_cycle_pass_the_check(tmp_path):
    # a chain and a diamond (mM of uM twice over) are no cycle; the project's own CellML files pass
    chain = '<units name="a"><unit units="b"/><unit units="c"/></units><units name="b"><unit units="c"/></units>'
    chain += '<units name="c"><unit units="metre"/></units><units name="uM"><unit units="a"/></units>'
    importer.check_units_network(_cyclic(tmp_path, "chain.cellml", units=chain))
    importer.check_units_network(importer.CONTRACTIONS["builtin:Land2017"])
    importer.check_units_network(EP_MODEL)


def test_a_cellml_file_that_is_not_xml_is_one_line(tmp_path, guarded, capsys):
    model = _write(tmp_path, "broken.cellml", '<?xml version="1.0"?>\n<model name="m"><component></model>\n')
    assert main(["fmu", "import", str(model), "-o", str(tmp_path / "out")]) == 2
    _one_error(capsys, str(model), "not well-formed XML", "line 2")


# -- 4. the name: an identifier of C and Modelica, of a sane length -------------------------------------


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("", "empty"),
        ("a" * 300, "longer than 63 characters"),
        ("a" * 64, "longer than 63 characters"),
        ("1abc", "must be a C identifier"),
        ("my-cell", "must be a C identifier"),
        ("int", "a keyword of C or Modelica"),
        ("model", "a keyword of C or Modelica"),
        ("landcardiomyocyte", "a project FMU has this name"),
        ("BiobotMechanics", "a project FMU has this name"),
    ],
)
def test_a_name_that_is_no_identifier_is_one_error_line(tmp_path, decay, guarded, capsys, name, why):
    assert main(["fmu", "import", str(decay), "--name", name, "-o", str(tmp_path / "out")]) == 2
    shown = repr(name) if len(name) <= 40 else repr(name[:24])
    _one_error(capsys, str(decay), f"--name {shown}", why)
    assert not (tmp_path / "out").exists()


def test_a_name_of_63_characters_is_taken():
    assert importer.name_problem("a" * importer.NAME_MAX) is None
    assert importer.name_problem("Land2017") is None


def test_a_default_name_that_is_too_long_asks_for_a_name(tmp_path, guarded, capsys):
    model = _write(tmp_path, "x" * 70 + ".mmt", DECAY)
    assert main(["fmu", "import", str(model), "-o", str(tmp_path / "out")]) == 2
    _one_error(capsys, "(from the file name): longer than 63 characters", "give --name")


# -- 5. modes: what the import writes follows the umask -------------------------------------------------


def test_what_the_import_writes_follows_the_umask(stateless):
    out = stateless.folder.parent
    written = [out, *(p for p in out.rglob("*") if "cmake" not in p.relative_to(out).parts)]
    assert stateless.folder in written and stateless.fmus[2] in written
    modes = {p: p.stat().st_mode & 0o777 for p in written}
    for p, mode in modes.items():  # the model folder was 0700 (tempfile.mkdtemp)
        assert mode == (0o777 if p.is_dir() else 0o666) & ~UMASK, (p, oct(mode))


# -- 6. steps and periods the import cannot finish -------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "said"),
    [
        (["--step", "1e-9"], "--step 1e-09: finer than 1e-07 s"),
        (["--step", "inf"], "--step inf: must be a number > 0 s"),
        (["--step", "nan"], "--step nan: must be a number > 0 s"),
        (["--step", "0"], "--step 0.0: must be a number > 0 s"),
        (
            ["--step", "1e-7", "--prepace-beats", "4"],
            "--prepace-beats 4 --step 1e-07: the import's runs (4 beat(s) of 1 s)",
        ),
        (["--prepace-beats", "100000"], "more than 3e+07"),
        (["--prepace-beats", "-1"], "--prepace-beats -1: must be >= 0"),
    ],
)
def test_a_step_or_pre_pacing_that_cannot_finish_is_refused_at_once(tmp_path, decay, guarded, capsys, options, said):
    assert main(["fmu", "import", str(decay), *options, "-o", str(tmp_path / "out")]) == 2
    _one_error(capsys, str(decay), said)
    assert not (tmp_path / "out").exists()


def test_the_step_bound_holds_the_budget_reference_and_the_warning_comes_first(tmp_path, decay, monkeypatch):
    # 2e7 internal steps (two beats of 1 s at 1e-7 s): about 20 s, said before anything is built
    monkeypatch.setattr(fmu_build, "build", lambda *a, **k: (_ for _ in ()).throw(FmuError("stop here")))
    with pytest.warns(UserWarning, match=r"decay\.mmt: --prepace-beats 2 --step 1e-07: .* 2e\+07 internal steps"):
        with pytest.raises(FmuError, match="stop here"):
            importer.import_model(decay, prepace_beats=2, step_s=1e-7, output_dir=tmp_path / "out")
    # RK4 at 1 us over 10 beats of 1.5 s, the error budget's reference (1.5e7 steps), is not refused
    assert 10 * 1.5 / 1e-6 <= importer.MAX_IMPORT_STEPS
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".decay.") or p.name == "decay"]


@pytest.mark.parametrize(
    ("period", "said"),
    [
        ("1e4", "--period 10000: 10000 s is longer than 60 s"),
        ("inf", "--period inf: must be a number > 0 s"),
        ("1e-4", "--period 0.0001: 0.0001 s must be longer than the model's stimulus (0.001 s)"),
    ],
)
def test_a_period_the_import_cannot_run_is_refused_at_once(tmp_path, guarded, capsys, period, said):
    # --period 1e4 used to run 1e7 exchanges (hours); inf and 1e-4 failed after the build
    options = ["--contraction", "builtin:Land2017", "--period", period, "-o", str(tmp_path / "out")]
    assert main(["fmu", "import", str(EP_MODEL), *options]) == 2
    _one_error(capsys, str(EP_MODEL), said)


# -- 7. outputs that would overwrite or delete earlier results ------------------------------------------


def test_a_folder_that_no_import_wrote_is_not_replaced(tmp_path, decay, guarded, capsys):
    out = tmp_path / "out"
    (out / "decay").mkdir(parents=True)
    (out / "decay" / "notes.txt").write_text("mine\n")
    assert main(["fmu", "import", str(decay), "-o", str(out)]) == 2
    _one_error(capsys, str(decay), "--name decay", "notes.txt", "would delete")
    assert (out / "decay" / "notes.txt").read_text() == "mine\n"
    (out / "decay" / "notes.txt").unlink()
    (out / "decay" / "variables.toml").write_text("# my own table\n")
    assert main(["fmu", "import", str(decay), "-o", str(out)]) == 2
    _one_error(capsys, "no import wrote (its variables.toml is not generated)")
    shutil.rmtree(out / "decay")
    (out / "decay").write_text("a file\n")
    assert main(["fmu", "import", str(decay), "-o", str(out)]) == 2
    _one_error(capsys, "is a file, not an imported model's folder")


def test_an_earlier_imports_folder_may_be_replaced(stateless):
    assert importer.earlier_import_problem(stateless.folder) is None


@pytest.mark.parametrize("what", ["fmi2 file", "fmu folder", "foreign cmake", "in the sources"])
def test_an_output_folder_the_build_would_damage_is_refused(tmp_path, decay, guarded, capsys, what):
    out = tmp_path / "out"
    out.mkdir()
    if what == "fmi2 file":
        (out / "fmi2").write_text("a file\n")
        said = "is a file, not a folder (the build writes its fmi2/ folder there)"
    elif what == "fmu folder":
        (out / "fmi3" / "decay.fmu").mkdir(parents=True)
        said = "decay.fmu is not an FMU file"
    elif what == "foreign cmake":  # fmi/build.py discards a cache of other sources as a moved one
        (out / "cmake").mkdir()
        (out / "cmake" / "CMakeCache.txt").write_text("CMAKE_PROJECT_NAME:STATIC=someone_else\n")
        said = "holds another CMake project's build"
    else:
        out = FMU_SOURCES / "framework"
        said = "lies in the project's FMU sources"
    before = sorted(p.name for p in out.rglob("*"))
    assert main(["fmu", "import", str(decay), "-o", str(out)]) == 2
    _one_error(capsys, str(decay), said)
    assert sorted(p.name for p in out.rglob("*")) == before


def test_an_output_folder_in_use_by_another_import_is_refused(tmp_path, decay, guarded, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with (out / importer.LOCK_FILE).open("a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fh.write("pid 1: fmu import other.mmt\n")
        fh.flush()
        assert main(["fmu", "import", str(decay), "-o", str(out)]) == 2
    _one_error(capsys, str(decay), f"-o {out}: another import is building in this folder (pid 1: fmu import other.mmt)")
    assert not (out / "decay").exists()


def test_a_killed_imports_leftovers_are_undone_by_the_next(stateless, tmp_path, decay, monkeypatch):
    # a SIGKILL between moving the earlier FMU aside and putting it back, and its temporary folder
    out = tmp_path / "out"
    (out / "fmi2").mkdir(parents=True)
    kept = out / "fmi2" / "decay.fmu.previous"
    shutil.copyfile(stateless.fmus[2], kept)
    (out / ".decay.0a1b2c3d").mkdir()
    (out / ".decay.0a1b2c3d" / "model.c").write_text("half\n")
    monkeypatch.setattr(fmu_build, "build", lambda *a, **k: (_ for _ in ()).throw(FmuError("stop here")))
    with pytest.raises(FmuError, match="stop here"):
        importer.import_model(decay, output_dir=out)
    assert (out / "fmi2" / "decay.fmu").read_bytes() == stateless.fmus[2].read_bytes()
    assert sorted(p.name for p in out.iterdir()) == [".import.lock", "fmi2"]
    assert [p.name for p in (out / "fmi2").iterdir()] == ["decay.fmu"]


# -- 7. options accepted without a word that cannot work --------------------------------------------------


def test_a_role_mapped_twice_and_empty_options_are_refused(tmp_path, decay, guarded, capsys):
    args = ["fmu", "import", str(decay), "-o", str(tmp_path / "out")]
    assert main([*args, "--map", "tension=cell.x", "--map", "tension=cell.T_active"]) == 2
    _one_error(capsys, str(decay), "--map tension=cell.T_active: tension is already mapped (--map tension=cell.x)")
    assert main(["fmu", "import", str(decay), "-o", ""]) == 2
    _one_error(capsys, "-o '': names no folder or file")  # the CLI's one check of every command's -o
    assert main([*args, "--mapping", ""]) == 2
    _one_error(capsys, str(decay), "--mapping '': empty")


def test_rush_larsen_on_a_model_without_gates_is_said(tmp_path, decay, monkeypatch):
    seen = {}
    prepare = importer.prepare
    monkeypatch.setattr(importer, "prepare", lambda *a: seen.setdefault("prep", prepare(*a)))
    monkeypatch.setattr(fmu_build, "build", lambda *a, **k: (_ for _ in ()).throw(FmuError("stop here")))
    with pytest.raises(FmuError, match="stop here"):
        importer.import_model(decay, solver="rush-larsen", output_dir=tmp_path / "out")
    assert any("no gating variables: every state advances by forward Euler" in n for n in seen["prep"].notes)


# -- 7. fmu info, fmu check and fmu build -----------------------------------------------------------------


@pytest.fixture
def bad_fmus(tmp_path):
    (tmp_path / "text.fmu").write_text("not a zip\n")
    (tmp_path / "folder.fmu").mkdir()
    with zipfile.ZipFile(tmp_path / "schema.fmu", "w") as z:  # fmpy's validation: a message of several lines
        z.writestr(
            "modelDescription.xml",
            '<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="e" guid="{1}">'
            '<CoSimulation modelIdentifier="e"/><ModelVariables/><ModelStructure/></fmiModelDescription>',
        )
    return tmp_path


@pytest.mark.parametrize(
    ("name", "said"),
    [
        ("text.fmu", "not an FMU (not a zip archive)"),
        ("folder.fmu", "a folder, not an FMU"),
        ("schema.fmu", "Missing child element"),
        ("nothere.fmu", "no such file"),
    ],
)
def test_fmu_info_and_check_of_an_unusable_fmu_are_one_line_and_exit_2(bad_fmus, capsys, name, said):
    path = str(bad_fmus / name)
    assert main(["fmu", "info", path]) == 2
    _one_error(capsys, path, said)
    # check: bad input (2), not an FMU that misses the interface (1); one line, not a second "binary" one
    assert main(["fmu", "check", path]) == 2
    out, err = capsys.readouterr()
    assert out.splitlines() == [out.splitlines()[0]] and path in out and said in out, out
    assert "binary cannot be loaded" not in out and not err


def test_fmu_info_and_check_of_an_empty_name_say_so(capsys):
    assert main(["fmu", "info", ""]) == 2
    _one_error(capsys, "empty: name an .fmu file")
    assert main(["fmu", "check", ""]) == 2
    assert "empty: name an .fmu file" in capsys.readouterr().out


def test_fmu_build_refuses_an_empty_or_damaging_build_folder_before_cmake(tmp_path, guarded, capsys):
    assert main(["fmu", "build", "--build-dir", ""]) == 2
    _one_error(capsys, "--build-dir '': empty")
    assert main(["fmu", "build", "--build-dir", str(FMU_SOURCES / "x")]) == 2
    _one_error(capsys, str(FMU_SOURCES / "x"), "lies in the project's FMU sources")
    assert not (FMU_SOURCES / "x").exists()
    (tmp_path / "cmake").mkdir()
    (tmp_path / "cmake" / "CMakeCache.txt").write_text("CMAKE_PROJECT_NAME:STATIC=someone_else\n")
    assert main(["fmu", "build", "--build-dir", str(tmp_path)]) == 2
    _one_error(capsys, "holds another CMake project's build")
    assert (tmp_path / "cmake" / "CMakeCache.txt").is_file()
