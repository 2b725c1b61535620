"""The coulomb friction law (friction.law = "coulomb", docs/mechanics.md) against its regularisation eps, and
its cost beside the paper's law.

1. Convergence: the four paper conditions, 60 s each, at eps = 16, 4, 1, 1/4, 1/16 and 1/64 times the default:
   speed and final heading, the step halvings, and the estimate of the eps -> 0 limit (Richardson at first
   order from the two finest: L = f(e/64) + (f(e/64) - f(e/16)) / 3), each eps's error against it. The
   default is the largest eps within 1 % of the limit on speed and 5 % on heading (the error budget).
2. No stall (--robots): the designed robot (scenarios/navigate/designed.toml from three start headings, 600 s
   or the core) and every point of the lever studies (studies/turning_*.toml at one v_reg_lat_m_s, which the
   coulomb law does not read) at eps = 1, 1/4, 1/16 and 1/64 times the default: complete or not, halvings.
3. The solve's tolerance on the normal forces the friction is held at (convex_step.FN_RTOL): VG 60 s at
   the default 1e-4 and at 1e-7, the differences in speed and heading.
4. Cost: a 60 s VS run with each law, alternated five times in this process: the median of the five
   ratios (coulomb / paper) and each law's median wall time.

Run: .venv/bin/python benchmarks/friction_limit.py [--robots] [--docs]   (about 1 minute; --robots 4 more)
--docs writes the tables into docs/mechanics.md and the figure docs/figures/coulomb_convergence.png.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.mechanics.force_laws import EPS_DEFAULT_M_S
from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

COULOMB = 'friction.law="coulomb"'
SCALES = (16, 4, 1, 1 / 4, 1 / 16, 1 / 64)
BUDGET = {"speed_um_s": 0.01, "final_heading_deg": 0.05}  # relative to the limit
LEVER_STUDIES = ("turning_gain", "turning_pacing", "turning_runtime_pacing", "turning_wave", "turning_robot")
DESIGNED_HEADINGS = (0.0, 90.0, 180.0)


def _run(scenario, normal_force_rtol: float | None = None) -> dict:
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.mechanics.convex_step import FN_RTOL

    t0 = time.perf_counter()
    with CoSimulation(scenario) as cs:
        if normal_force_rtol is not None:
            cs.mech._params[FN_RTOL] = normal_force_rtol
        result = cs.run(keep_rows=False)
        halvings = cs.mech.halvings
    m = result.metrics
    return {
        "complete": result.complete,
        "message": result.message,
        "speed_um_s": m.get("speed_um_s"),
        "final_heading_deg": m.get("final_heading_deg"),
        "time_to_target_s": m.get("time_to_target_s"),
        "halvings": halvings,
        "wall_s": time.perf_counter() - t0,
    }


def _paper(condition: str, eps_m_s: float) -> dict:
    from biobot_cosim.cosim.checks import load_checked

    return _run(load_checked(PAPER_SCENARIOS[condition], [COULOMB, f"friction.eps_m_s={eps_m_s!r}"]))


def figure(eps: list[float], got: dict, limit: dict, path) -> None:
    """Each metric's relative distance from its limit against eps, with the budget and the default."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
    for ax, metric, title in zip(axes, BUDGET, ("speed", "final heading"), strict=True):
        for (c, m), value in limit.items():
            if m == metric:
                err = [max(abs(got[(c, e)][m] / value - 1.0), 1e-7) for e in eps[:-1]]
                ax.loglog(eps[:-1], err, "o-", label=c)
        ax.axhline(BUDGET[metric], color="k", ls="--", lw=0.8, label=f"budget {100 * BUDGET[metric]:g} %")
        ax.axvline(EPS_DEFAULT_M_S, color="grey", ls=":", lw=0.8, label="default eps")
        ax.set_xlabel("friction.eps_m_s (m/s)")
        ax.set_ylabel(f"|{title} / limit - 1|")
        ax.legend(fontsize=7)
    fig.suptitle("coulomb law: distance from the eps -> 0 limit (60 s runs)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def convergence(pool, figure_path=None) -> tuple[list[str], float]:
    eps = [EPS_DEFAULT_M_S * s for s in SCALES]
    jobs = {(c, e): pool.submit(_paper, c, e) for e in eps for c in PAPER_SCENARIOS}
    got = {k: j.result() for k, j in jobs.items()}
    lines = [
        "| eps (m/s) | "
        + " | ".join(f"{c} speed (um/s)" for c in PAPER_SCENARIOS)
        + " | AG heading (deg) | VG heading (deg) "
        "| halvings (AS, VS, AG, VG) |",
        "|---|" + "---|" * (len(PAPER_SCENARIOS) + 3),
    ]
    for e in eps:
        r = [got[(c, e)] for c in PAPER_SCENARIOS]
        if not all(x["complete"] for x in r):
            cells = [f"stalled: {x['message']}" if not x["complete"] else f"{x['speed_um_s']:.3f}" for x in r]
            lines.append(f"| {e:.4g} | " + " | ".join(cells) + " | | | |")
            continue
        lines.append(
            f"| {e:.4g}{' (default)' if e == EPS_DEFAULT_M_S else ''} | "
            + " | ".join(f"{x['speed_um_s']:.3f}" for x in r)
            + f" | {got[('AG', e)]['final_heading_deg']:.4f} | {got[('VG', e)]['final_heading_deg']:.4f} | "
            + ", ".join(str(x["halvings"]) for x in r)
            + " |"
        )
    # the limit, and each eps's worst relative error against it
    fine, finer = eps[-2], eps[-1]
    limit = {}
    for c in PAPER_SCENARIOS:
        for metric in BUDGET:
            if metric == "final_heading_deg" and c.endswith("S"):
                continue  # the straight runs do not turn
            a, b = got[(c, fine)][metric], got[(c, finer)][metric]
            limit[(c, metric)] = b + (b - a) / 3.0
    lines.append(
        "| limit (Richardson) | "
        + " | ".join(f"{limit[(c, 'speed_um_s')]:.3f}" for c in PAPER_SCENARIOS)
        + f" | {limit[('AG', 'final_heading_deg')]:.4f} | {limit[('VG', 'final_heading_deg')]:.4f} | |"
    )
    lines += [
        "",
        "| eps (m/s) | worst error on speed | worst error on heading | within the budget (1 %, 5 %) |",
        "|---|---|---|---|",
    ]
    chosen = None
    for e in eps:
        err = {
            metric: max(abs(got[k[0], e][metric] / v - 1.0) for k, v in limit.items() if k[1] == metric)
            for metric in BUDGET
        }
        inside = all(err[m] <= BUDGET[m] for m in BUDGET)
        if inside and chosen is None:
            chosen = e
        lines.append(
            f"| {e:.4g} | {100 * err['speed_um_s']:.2f} % | {100 * err['final_heading_deg']:.2f} % "
            f"| {'yes' if inside else 'no'} |"
        )
    lines += ["", f"The largest eps within the budget: {chosen:.4g} m/s; the default: {EPS_DEFAULT_M_S:.4g} m/s."]
    if figure_path is not None:
        figure(eps, got, limit, figure_path)
        lines += ["", f"![distance from the limit against eps](figures/{figure_path.name})"]
    return lines, chosen


def _lever_runs():
    """Every lever study's points at the calibrated v_reg_lat_m_s, under the coulomb law (the Scenario objects)."""
    from biobot_cosim.studies.designs import design_points
    from biobot_cosim.studies.plan import plan_runs
    from biobot_cosim.studies.study_file import load_study

    out = []
    for name in LEVER_STUDIES:
        study = load_study(CHECKOUT_DIR / "studies" / f"{name}.toml", [COULOMB])
        points = design_points(study.design)
        points = points[points["v_reg_lat_m_s"] == 8.79e-5]
        out += [(name, run.values, run.scenario) for run in plan_runs(study, points)]
    return out


def robots(pool) -> list[str]:
    from biobot_cosim.cosim.scenario import load

    designed = CHECKOUT_DIR / "scenarios" / "navigate" / "designed.toml"
    lines = [
        "| eps (m/s) | runs | complete | step halvings (most in one run) "
        "| designed robot: arrived, time to the core (s) |"
    ]
    lines.append("|---|---|---|---|---|")
    levers = _lever_runs()
    for s in SCALES[2:]:
        e = EPS_DEFAULT_M_S * s
        eps = f"friction.eps_m_s={e!r}"
        scenarios = [load(designed, [f"simulation.start_heading_deg={h}", eps]) for h in DESIGNED_HEADINGS]
        scenarios += [load(sc.path, [*sc.overrides, eps]) for _, _, sc in levers]
        got = list(pool.map(_run, scenarios))
        nav = got[: len(DESIGNED_HEADINGS)]
        times = ", ".join(f"{x['time_to_target_s']:.1f}" if x["time_to_target_s"] else "-" for x in nav)
        lines.append(
            f"| {e:.4g} | {len(got)} | {sum(x['complete'] for x in got)} | {sum(x['halvings'] for x in got)} "
            f"({max(x['halvings'] for x in got)}) | {sum(bool(x['time_to_target_s']) for x in nav)} of "
            f"{len(nav)}: {times} |"
        )
    lines += [
        "",
        f"Runs: the designed robot from {', '.join(f'{h:g}' for h in DESIGNED_HEADINGS)} deg and the {len(levers)} "
        f"points of {', '.join(LEVER_STUDIES)} at v_reg_lat_m_s = 8.79e-5 (not read by the coulomb law).",
    ]
    return lines


def _vg(normal_force_rtol: float) -> dict:
    from biobot_cosim.cosim.checks import load_checked

    return _run(load_checked(PAPER_SCENARIOS["VG"], [COULOMB]), normal_force_rtol)


def normal_force_tolerance(pool) -> list[str]:
    default, tight = pool.map(_vg, (1e-4, 1e-7))
    return [
        f"- VG 60 s, the held normal forces converged to 1e-4 (the default) and to 1e-7 of the largest: speed "
        f"{default['speed_um_s']:.6f} and {tight['speed_um_s']:.6f} um/s "
        f"({abs(default['speed_um_s'] / tight['speed_um_s'] - 1):.1e} apart), heading "
        f"{default['final_heading_deg']:.6f} and {tight['final_heading_deg']:.6f} deg "
        f"({abs(default['final_heading_deg'] / tight['final_heading_deg'] - 1):.1e} "
        f"apart); wall {default['wall_s']:.2f} and {tight['wall_s']:.2f} s"
    ]


def cost(repeats: int = 5) -> list[str]:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    laws = {"paper": [], "coulomb": [COULOMB]}
    walls = {k: [] for k in laws}
    for _ in range(repeats):
        for law, extra in laws.items():
            sc = load_checked(PAPER_SCENARIOS["VS"], extra)
            t0 = time.perf_counter()
            with CoSimulation(sc) as cs:
                cs.run(keep_rows=False)
            walls[law].append(time.perf_counter() - t0)
    ratios = [c / p for p, c in zip(walls["paper"], walls["coulomb"], strict=True)]
    return [
        f"- a 60 s VS run, {repeats} of each law alternated in one process: paper "
        f"{statistics.median(walls['paper']):.2f} s, "
        f"coulomb (eps {EPS_DEFAULT_M_S:g} m/s) {statistics.median(walls['coulomb']):.2f} s (medians); the ratio "
        f"coulomb / paper {statistics.median(ratios):.2f} (median of the {repeats} pairs; "
        f"{min(ratios):.2f}-{max(ratios):.2f})"
    ]


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import measured_by, write_block

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", action="store_true", help="also the designed robot and the lever studies (no stall)")
    ap.add_argument("--docs", action="store_true", help="write the tables into docs/mechanics.md")
    args = ap.parse_args(argv)
    command = "python benchmarks/friction_limit.py" + (" --robots" if args.robots else "") + " --docs"
    blocks = {}
    with ProcessPoolExecutor(2) as pool:
        figure_path = CHECKOUT_DIR / "docs" / "figures" / "coulomb_convergence.png" if args.docs else None
        blocks["coulomb convergence"], chosen = convergence(pool, figure_path)
        print("\n".join(blocks["coulomb convergence"]), flush=True)
        blocks["coulomb normal-force tolerance"] = normal_force_tolerance(pool)
        print("\n".join(blocks["coulomb normal-force tolerance"]), flush=True)
        if args.robots:
            blocks["coulomb no stall"] = robots(pool)
            print("\n".join(blocks["coulomb no stall"]), flush=True)
    blocks["coulomb cost"] = cost()
    print("\n".join(blocks["coulomb cost"]))
    if args.docs:
        doc = CHECKOUT_DIR / "docs" / "mechanics.md"
        for name, lines in blocks.items():
            write_block(doc, name, lines, measured_by(command))
        print(f"wrote {doc}")
    return 0 if chosen == EPS_DEFAULT_M_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
