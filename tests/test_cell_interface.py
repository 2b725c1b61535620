"""The interface check and the FMU build outputs."""

import zipfile

from fmpy.validation import validate_fmu

from biobot_cosim.cells.interface import check_fmu
from biobot_cosim.cli import main
from biobot_cosim.fmi.units import unit_factor


def test_built_fmus_pass_fmpy_validate(land_fmus):
    for path in land_fmus.values():
        assert validate_fmu(str(path)) == []


def test_land_fmu_meets_the_full_interface(land_fmus):
    for path in land_fmus.values():
        assert check_fmu(path, strict=True) == []


def test_check_lists_every_missing_variable(land_fmus, tmp_path):
    # remove two required variables from a copy of the model description: both must be reported
    src = land_fmus[2]
    bad = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="tau_sign"', b'name="tau_sign_x"').replace(b'name="gain"', b'name="gain_x"')
            zout.writestr(item, data)
    problems = check_fmu(bad)
    assert any(p.startswith("tau_sign: missing") for p in problems)
    assert any(p.startswith("gain: missing") for p in problems)
    assert main(["fmu", "check", str(bad)]) == 1


def test_check_reports_a_file_that_is_not_an_fmu(tmp_path):
    f = tmp_path / "x.fmu"
    f.write_text("not a zip")
    assert "not an FMU" in check_fmu(f)[0]


def test_unit_factors():
    assert unit_factor("kPa", "Pa") == 1e3
    assert unit_factor("%", "1") == 0.01
