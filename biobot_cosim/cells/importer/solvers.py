"""The solver of the generated FMU: Rush-Larsen for the gating variables and forward Euler for the rest, or
classical RK4, at an internal step.

Takes the Myokit model and its membrane potential; gives the gating variables Rush-Larsen advances
(``gating_variables``: state -> its steady state and time constant, or its rates) and, once the model is
prepared, the solver and step an import uses (``choose``: the options, else the defaults below).
"""

from __future__ import annotations

from .common import Prepared

SOLVERS = {"rush-larsen": 0, "rk4": 1}
# the default internal step of each solver [s], chosen by the error budget of
# benchmarks/bench_cell_import.py (peak Ca and peak tension within 1 % of a 1 us reference)
DEFAULT_STEP_S = {"rush-larsen": 2e-5, "rk4": 1e-4}
# the finest --step: a tenth of the 1 us reference of the error budget (the finest step any model here
# needs); at about 1 us of wall time per internal step (Beeler-Reuter 1977 + Land 2017), a joint at 1e-7 s
# costs 10 s per simulated second, a 60 s robot run of eight joints more than an hour
MIN_STEP_S = 1e-7


def gating_variables(model, vm) -> dict:
    """state qname -> ("alpha_beta", alpha, beta) or ("inf_tau", inf, tau): the states of Hodgkin-Huxley
    form in the membrane potential ``vm`` (none without one). Found before a contraction joins (its
    states are not of that form)."""
    import myokit.lib.hh as hh

    rl = {}
    if vm is None:
        return rl
    for x in model.states():
        if x is vm:
            continue
        try:
            ab = hh.get_alpha_and_beta(x, vm)
            it = None if ab else hh.get_inf_and_tau(x, vm)
        except Exception:  # noqa: BLE001 - myokit's shape checks raise on odd equations
            ab = it = None
        if ab:
            rl[x.qname()] = ("alpha_beta", ab[0], ab[1])
        elif it:
            rl[x.qname()] = ("inf_tau", it[0], it[1])
    return rl


def choose(prep: Prepared, solver: str | None, step_s: float | None) -> tuple[str, float]:
    """The solver (Rush-Larsen where the model has gates, else RK4) and its internal step [s]; Rush-Larsen
    asked for on a model without gates is said in a note."""
    if solver == "rush-larsen" and not prep.rl:
        prep.notes.append(
            "--solver rush-larsen: the model has no gating variables: every state advances by forward Euler"
        )
    solver = solver or ("rush-larsen" if prep.rl else "rk4")
    return solver, step_s or DEFAULT_STEP_S[solver]
