"""Does a controller FMU run in libcosim as the native orchestrator runs it? The measurement behind
docs/interop.md's one-step-delay argument (issue 29): the ventricular robot 45 deg off the core
(scenarios/navigate/V_45.toml) steered by the project's DifferenceController FMU, exported with
``export-ssp`` (the FMU a component of its own) and run in libcosim, against three native Jacobi runs:

1. the FMU as the native master calls it (gains at t_k from the O2 at t_k): the issue's 1e-6 comparison;
2. the same law one communication step late (benchmarks/delayed_difference.py): what a fixed-step master
   does with a direct-feedthrough component between the mechanics and the cells;
3. the paper's built-in law inside the mechanics FMU (the package without a controller component).

Run: .venv/bin/python benchmarks/controller_fmu_delay.py [duration_s]        (default 10 s, about 1 min)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.paths import CHECKOUT_DIR
from biobot_cosim.system.interop import LIMIT, differences, libcosim_clock, matching_overrides, run_libcosim, run_native
from biobot_cosim.system.ssp import export_ssp

V_45 = CHECKOUT_DIR / "scenarios" / "navigate" / "V_45.toml"
FMU = ['controller.law="fmu"', 'controller.fmu="builtin:DifferenceController"']
DELAYED = [
    'controller.law="python"',
    f'controller.python="{(Path(__file__).parent / "delayed_difference.py").as_posix()}:DelayedDifference"',
    'controller.rate="step"',
    "controller.t_enable_s=0.0",
]


def main(duration_s: float = 10.0) -> int:
    base = load_checked(V_45, [f"simulation.duration_s={duration_s!r}"])
    matching = matching_overrides(base, duration_s)
    fmu = load_checked(V_45, matching + FMU)
    sim = fmu.simulation
    with tempfile.TemporaryDirectory() as tmp:
        ssp = Path(tmp) / "v45_fmu.ssp"
        export = export_ssp(fmu, ssp)
        lib = run_libcosim(ssp, sim.dt_comm_s, sim.n_comm, export)
        builtin = load_checked(V_45, matching)
        ssp_b = Path(tmp) / "v45_builtin.ssp"
        lib_builtin = run_libcosim(ssp_b, sim.dt_comm_s, sim.n_comm, export_ssp(builtin, ssp_b))
    clock = libcosim_clock(sim.dt_comm_s)
    native = run_native(fmu, clock)
    delayed = run_native(
        load_checked(V_45, matching + DELAYED + ["controller.parameters.dt_s=" + repr(sim.dt_comm_s)]), clock
    )
    native_builtin = run_native(builtin, clock)
    print(f"V_45, {duration_s:g} s, dt {sim.dt_comm_s:g} s, the native runs on libcosim's clock; limit {LIMIT:g}")
    for label, ref, other in (
        ("controller FMU in libcosim vs the native FMU run (gains from O2 at t_k)", native, lib),
        ("controller FMU in libcosim vs the native law one step late", delayed, lib),
        ("the native FMU run vs the native law one step late (the delay's own effect)", native, delayed),
        ("built-in law in the mechanics FMU: libcosim vs native", native_builtin, lib_builtin),
    ):
        d = differences(ref, other)
        print(f"{label}:\n  " + ", ".join(f"{q} {v:.3g}" for q, v in d.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0))
