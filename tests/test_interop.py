"""Cross-tool agreement of the cell model: fmpy vs libcosimpy (FMI 2.0), and the Modelica twin
through rumoca, on the isometric and length-ramp protocols."""

import pytest

from biobot_cosim.cells.interop import PROTOCOLS, max_relative_difference, run_fmpy, run_libcosim, run_rumoca


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_libcosim_matches_fmpy(land_fmus, protocol):
    # same binary, same step, same held inputs: differences are only rounding (limit 1e-6)
    a = run_fmpy(land_fmus[2], PROTOCOLS[protocol])
    b = run_libcosim(land_fmus[2], PROTOCOLS[protocol])
    assert max_relative_difference(a, b) < 1e-6


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_modelica_twin_matches_the_c_fmu(land_fmus, protocol):
    # rumoca integrates the Modelica twin with a variable-step solver; the C FMU uses RK4 at 0.1 ms
    # with inputs held over 1 ms steps: the limit is 0.5 % of peak T_active over two beats
    a = run_fmpy(land_fmus[2], PROTOCOLS[protocol])
    b = run_rumoca(PROTOCOLS[protocol])
    assert max_relative_difference(a, b) < 5e-3


@pytest.mark.slow  # three importers and a report (about 1.5 s): the slow tier, which CI runs too
def test_interop_command_writes_the_report(land_fmus, tmp_path):
    from biobot_cosim.cli import main

    assert main(["interop", "-o", str(tmp_path)]) == 0  # exit 0: every tool within its limit
    table = (tmp_path / "interop.md").read_text()
    assert "rumoca (Modelica)" in table and "NO" not in table
    assert (tmp_path / "interop_ramp.png").stat().st_size > 10_000


@pytest.mark.slow  # the same tools as the Land model's tests above, on HillTwitch (6 s): make test-slow
def test_second_cell_model_agrees_across_tools(land_fmus, tmp_path):
    # HillTwitch: the same C framework, its own equations, and its own Modelica twin
    from biobot_cosim.cli import main

    assert main(["interop", "--model", "HillTwitch", "-o", str(tmp_path)]) == 0
    assert "NO" not in (tmp_path / "interop.md").read_text()
