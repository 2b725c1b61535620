"""What the paper's friction law's regularisation decides, and where the coulomb law's legs are: the figures of
docs/mechanics.md ("The friction laws").

0. The law itself: the paper's forward law (the coefficients blended by s = tanh(v / v_reg)) at v_reg 2e-4,
   1e-4 and 1.25e-5 m/s under the front corner's load at the stall (26.3 uN): its peak forward resistance
   over F_n (without the viscous term) and where it peaks, and its slope at 1.3 v_reg, where the legs
   slide when the step stalls (positive: negative damping).
1. Where the legs slip: the four paper conditions, 60 s, each law at its defaults. Per run, over t >= 5 s and
   the legs in contact (F_n > 0), sampled after every communication step: the share of the time each leg's
   forward slip is inside the regularised band (paper: |v_f| < v_reg_m_s; coulomb: |v| < eps_m_s, a leg
   that sticks) and the lateral slip inside its band (paper: |v_l| < v_reg_lat_m_s), and the median |v_f|.
2. The heading against the lateral regularisation (the paper's law): VG and AG, 60 s, with
   friction.v_reg_lat_m_s at 1, 1/2, 1/4, 1/8 and 1/16 of its calibrated value.

(The stall of the paper's law below its v_reg_m_s: benchmarks/vreg_limit.py.)

Run: .venv/bin/python benchmarks/paper_law_regularisation.py [--docs]   (about a minute on 2 cores)
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

V_REG_LAT_SCALES = (1, 1 / 2, 1 / 4, 1 / 8, 1 / 16)
SETTLE_S = 5.0


def law_table() -> list[str]:
    from biobot_cosim.mechanics.force_laws import FrictionParameters, forward_friction_with_slope

    fn = 26.3e-6
    lines = [
        "| v_reg (m/s) | peak forward resistance / F_n (Coulomb part) | at v (um/s) "
        "| dF/dv at 1.3 v_reg, viscous part too "
        "(N.s/m) |",
        "|---|---|---|---|",
    ]
    for v_reg in (2e-4, 1e-4, 1.25e-5):
        law = FrictionParameters(v_reg_m_s=v_reg, sigma_visc_N_s_m=0.0).forward_law_si()
        v = np.linspace(1e-8, 10 * v_reg, 200001)
        force, _, _ = forward_friction_with_slope(v, fn, **law)
        peak = int(np.argmax(-force))
        _, slope, _ = forward_friction_with_slope(
            1.3 * v_reg, fn, **FrictionParameters(v_reg_m_s=v_reg).forward_law_si()
        )
        lines.append(f"| {v_reg:g} | {-force[peak] / fn:.3f} | {v[peak] * 1e6:.1f} | {float(slope):+.2e} |")
    return lines


def _slip(condition: str, law: str) -> dict:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    sc = load_checked(PAPER_SCENARIOS[condition], [f'friction.law="{law}"'])
    samples = []
    with CoSimulation(sc) as cs:
        mech, advance = cs.mech, cs.mech.advance

        def logged(*args, **kwargs):
            advance(*args, **kwargs)
            if mech.t_s >= SETTLE_S:
                samples.append(np.column_stack([mech.leg_velocities_m_s[:, :2], mech.leg_normal_forces_N]))

        mech.advance = logged
        result = cs.run(keep_rows=False)
    f = sc.friction
    s = np.array(samples)  # (time, leg, [v_f, v_l, F_n])
    touching = s[:, :, 2] > 0
    vf, vl = np.abs(s[:, :, 0])[touching], np.abs(s[:, :, 1])[touching]
    if law == "paper":
        fwd_band, lat_band = vf < f.v_reg_m_s, vl < (f.v_reg_lat_m_s or f.v_reg_m_s)
    else:
        fwd_band = lat_band = np.hypot(vf, vl) < f.eps_m_s
    return {
        "complete": result.complete,
        "fwd": float(np.mean(fwd_band)),
        "lat": float(np.mean(lat_band)),
        "median_um_s": float(np.median(vf) * 1e6),
        "speed_um_s": result.metrics["speed_um_s"],
    }


def _heading(condition: str, scale: float) -> float:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    sc = load_checked(PAPER_SCENARIOS[condition], [])
    v_reg_lat = sc.friction.v_reg_lat_m_s * scale
    with CoSimulation(load_checked(PAPER_SCENARIOS[condition], [f"friction.v_reg_lat_m_s={v_reg_lat!r}"])) as cs:
        return cs.run(keep_rows=False).metrics["final_heading_deg"]


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import publish

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", action="store_true", help="write the tables into docs/mechanics.md")
    args = ap.parse_args(argv)
    shape = law_table()
    with ProcessPoolExecutor(2) as pool:
        slips = {(c, law): pool.submit(_slip, c, law) for law in ("paper", "coulomb") for c in PAPER_SCENARIOS}
        headings = {(c, s): pool.submit(_heading, c, s) for s in V_REG_LAT_SCALES for c in ("VG", "AG")}
        band = [
            "| run | law | in the forward band | in the lateral band | median forward slip (um/s) | speed (um/s) |",
            "|---|---|---|---|---|---|",
        ]
        for (c, law), job in slips.items():
            r = job.result()
            what = "abs(v_f) < v_reg, abs(v_l) < v_reg_lat" if law == "paper" else "sticking: speed < eps"
            band.append(
                f"| {c} | {law} ({what}) | {100 * r['fwd']:.1f} % | {100 * r['lat']:.1f} % | {r['median_um_s']:.1f} | "
                f"{r['speed_um_s']:.3f} |"
            )
        sweep = [
            "| v_reg_lat scale | VG heading (deg) | AG heading (deg) | VG heading / scale | VG/AG |",
            "|---|---|---|---|---|",
        ]
        for s in V_REG_LAT_SCALES:
            vg, ag = headings[("VG", s)].result(), headings[("AG", s)].result()
            sweep.append(f"| 1/{1 / s:g} | {vg:.3f} | {ag:.3f} | {vg / s:.2f} | {vg / ag:.2f} |")
    blocks = {"friction paper law shape": shape, "friction slip bands": band, "friction lateral regularisation": sweep}
    doc = CHECKOUT_DIR / "docs" / "mechanics.md"
    publish(blocks, doc, "python benchmarks/paper_law_regularisation.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
