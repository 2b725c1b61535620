"""Per-arm pacing at run time (controller.pacing; docs/controller-interface.md, docs/cell-model-interface.md):
the cells' stimulus inputs, the master's pacer, a controller's period commands and their checks."""

import json
import math

import numpy as np
import pytest
from helpers import assert_a_bad_controller_ends_the_run

import biobot_cosim as bc
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.pacing import NONE_YET_S, Pacer
from biobot_cosim.errors import ScenarioError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import CHECKOUT_DIR as REPO_ROOT
from biobot_cosim.paths import PAPER_SCENARIOS

PACE_ARMS = REPO_ROOT / "examples" / "controllers" / "pace_arms.py"


def _runs(base, seconds, extra=()):
    sets = {"simulation.duration_s": seconds, **dict(extra)}
    own = bc.run(base, set=sets)
    paced = bc.run(base, set={**sets, "controller.pacing": True})
    return own, paced


@pytest.mark.parametrize(
    "base, cell",
    [
        (PAPER_SCENARIOS["VG"], {}),
        (PAPER_SCENARIOS["AS"], {"cell.fmu": "builtin:fmi3/LandCardiomyocyte"}),
        (REPO_ROOT / "scenarios" / "hill_twitch.toml", {}),
        (PAPER_SCENARIOS["VG"], {"cell.left_parameters.phase_offset": -2.0}),  # measured 3e-8
    ],
    ids=["land-fmi2-VG", "land-fmi3-AS", "hilltwitch", "negative-phase"],
)
def test_the_masters_stimuli_at_the_cells_own_period_are_their_own_clock(land_fmus, base, cell):
    # the pacer fires each joint where its own clock would start a beat (wave delay and phase included):
    # the same run up to rounding in the beat time (t - t_stim against fmod(t - phase_offset, T_period)).
    # Measured over 3 s: Land 1e-17 relative in alpha and 3e-21 N.m in torque (VS identical metrics);
    # HillTwitch 2.5e-9 of its peak torque (its contacts amplify the rounding)
    own, paced = _runs(base, 3.0, cell)
    assert paced.metadata["controller"]["pacing"]["stimuli"] >= 2 * 2  # both arms beat at 1.5 s or faster
    a, b = own.timeseries, paced.timeseries
    tau = [c for c in a.columns if c.endswith("_tau_Nm")]
    scale = np.abs(a[tau].to_numpy()).max()
    assert np.abs(a[tau].to_numpy() - b[tau].to_numpy()).max() <= 1e-7 * scale
    for k in ("distance_mm", "final_heading_deg", "speed_um_s"):
        assert paced.metrics[k] == pytest.approx(own.metrics[k], rel=1e-7, abs=1e-6)  # a straight run: heading ~0


@pytest.mark.parametrize("version", [2, 3])
def test_a_stimulus_inside_a_step_starts_the_beat_at_its_time(land_fmus, version):
    # the master may fire inside a communication step: alpha (prescribed transient, tau_ttp 80 ms) follows
    # t - t_stim from that instant, and t - t_stim_prev before it
    path = fmu_build.fmu_path("LandCardiomyocyte", version)
    s, prev, dt = 0.0123, -1.0, 1e-3
    with FmuInstance(path, "p", inputs=["lambda", "dlambda_dt", "t_stim", "t_stim_prev"], outputs=["alpha"]) as f:
        f.initialize(0.0, {"pace_source": 1, "t_stim": s, "t_stim_prev": prev, "T_period": 1.5})
        rows = []
        for k in range(60):
            out = f.exchange(k * dt, dt, np.array([1.0, 0.0, s, prev]))
            rows.append(((k + 1) * dt, float(out[0])))
    for t, alpha in rows:
        since = t - s if t >= s else t - prev
        want = 0.5 * (1 - math.cos(math.pi * since / 0.080)) if since <= 0.080 else math.exp(-(since - 0.080) / 0.2)
        assert alpha == pytest.approx(want, abs=1e-12)


def test_the_pacer_fires_each_joint_after_its_arm_and_a_late_command_at_once():
    # left arm: J1..J4 on the wave 0.25 s apart, every 1.5 s from t = 0; right arm: phase 0.3 s
    clocks = np.array([[1.5, 0.25 * i] for i in range(4)] + [[1.5, 0.3 + 0.25 * i] for i in range(4)])
    p = Pacer(clocks, period_min_s=0.33)
    # at t = 0: the left J1's beat at 0; J2 (due 0.25 s) still in its previous beat at -1.25 s
    assert p.t_stim_s[0] == 0.0 and p.t_stim_s[1] == pytest.approx(-1.25) and p.t_stim_prev_s[1] == pytest.approx(-2.75)
    assert p.beats(0.0)[0] == (1, 0)  # the right arm's first beat comes at 0.3 s
    dt = 0.01
    for k in range(100):  # to t = 1.0 s
        p.advance(k * dt, dt)
    assert p.t_stim_s[3] == pytest.approx(0.75) and p.t_stim_s[4] == pytest.approx(0.3)
    # a command at t = 1.0 s for the left arm, 0.5 s: its beat would have been at 0.5 s, so it fires now
    p.command((0.5, None))
    assert p.advance(1.0, dt) and p.history[0][-1] == pytest.approx(1.0)
    for k in range(101, 160):
        p.advance(k * dt, dt)
    # by t = 1.6 s the left arm fired at 1.0 and 1.5 s; its J2 follows 0.25 s later (1.25 s, before it 0.25 s),
    # its J4 0.75 s later: the beat of 1.0 s reaches J4 only at 1.75 s, so J4 is still in the beat of 0.75 s
    assert p.history[0][-2:] == pytest.approx([1.0, 1.5])
    assert (p.t_stim_s[1], p.t_stim_prev_s[1]) == pytest.approx((1.25, 0.25))
    assert (p.t_stim_s[3], p.t_stim_prev_s[3]) == pytest.approx((0.75, -0.75))
    assert p.beats(1.6)[0] == (3, 1)  # left: 0, 1.0, 1.5; right: 0.3 (1.8 to come)
    assert p.beats(1.6)[1] == pytest.approx((0.1 / 0.5, 1.3 / 1.5))
    with pytest.raises(ScenarioError, match="L_J2 beats every 1 s and L_J1 every 1.5 s"):
        Pacer(np.array([[1.5, 0.0], [1.0, 0.1]] + [[1.5, 0.0]] * 6), 0.33)
    with pytest.raises(ScenarioError, match="R_J2 fires 0.1 s before R_J1"):
        Pacer(np.array([[1.5, 0.0]] * 4 + [[1.5, 0.2], [1.5, 0.1], [1.5, 0.2], [1.5, 0.2]]), 0.33)
    assert NONE_YET_S < -1e8


def test_a_commanded_period_moves_the_arms_beats_and_the_controller_sees_them(tmp_path):
    # the left arm paced every 0.75 s from t_enable 1 s (its next beat, due at 0.75 s, fires at once); the
    # right arm keeps its 1.5 s. Each beat's start is a zero of alpha (the transient restarts from 0).
    (tmp_path / "ctl.py").write_text(
        "class Fast:\n"
        "    def reset(self, info):\n        self.seen = []\n"
        "    def step(self, obs):\n"
        "        self.seen.append(obs.beat)\n"
        "        return {'gain_L': 1.0, 'gain_R': 1.0, 'period_L_s': 0.75}\n"
    )
    (tmp_path / "fast.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "fast"\n'
        "[simulation]\nduration_s = 4.6\n[output]\ninterval_s = 0.002\n"
        '[controller]\nlaw = "python"\npython = "ctl.py:Fast"\npacing = true\nrate = "beat"\nt_enable_s = 1.0\n'
    )
    r = bc.run(tmp_path / "fast.toml", output=tmp_path / "out")
    assert r.complete
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert meta["controller"]["pacing"]["period_s"] == [0.75, 1.5]
    df = r.timeseries

    def starts(col):
        a = df[col].to_numpy()
        t = df.index.to_numpy()
        k = np.flatnonzero((a[1:-1] < a[:-2]) & (a[1:-1] <= a[2:]) & (a[1:-1] < 5e-3)) + 1
        return t[k]

    j1 = df.columns[df.columns.str.endswith("J1_alpha")]
    left, right = starts(j1[0]), starts(j1[1])
    np.testing.assert_allclose(left, [1.0, 1.75, 2.5, 3.25, 4.0], atol=0.0025)
    np.testing.assert_allclose(right, [1.5, 3.0, 4.5], atol=0.0025)
    # J2 fires on the wave after J1 (1 mm / v_C = 0.25 s), at the new period too
    left_j2 = starts(df.columns[df.columns.str.endswith("L_J2_alpha")][0])
    np.testing.assert_allclose(left_j2[:3], [0.25, 1.25, 2.0], atol=0.0025)
    # called once a left beat (rate beat): first at t_enable (1.0 s, in the beat of 0 s), then at each beat's
    # first communication point: 1.002 (the beat its command fired at 1.0 s), 1.75, 2.5, 3.25, 4.0
    assert meta["timings_s"]["controller_calls"] == 6


BAD = {
    "nan": ("{'gain_L': 1.0, 'gain_R': 1.0, 'period_L_s': float('nan')}", "returned period_L_s = nan"),
    "short": (
        "{'gain_L': 1.0, 'gain_R': 1.0, 'period_R_s': 0.1}",
        "returned period_R_s = 0.1 s, outside [period_min_s = 0.33, period_max_s = 6]",
    ),
    "key": ("{'gain_L': 1.0, 'gain_R': 1.0, 'period_L': 1.0}", "returned the key 'period_L'"),
    "gainless": ("{'period_L_s': 1.0}", "without gain_L"),
    "text": ("{'gain_L': 1.0, 'gain_R': 1.0, 'period_L_s': 'fast'}", "returned period_L_s = 'fast'"),
}


@pytest.mark.parametrize("case", sorted(BAD) + ["off"])
def test_a_bad_period_command_ends_the_run_in_one_line_and_keeps_the_rows(case, tmp_path):
    body, message = BAD.get(case, ("{'gain_L': 1.0, 'gain_R': 1.0, 'period_L_s': 1.0}", "controller.pacing is off"))
    code = f"class Bad:\n    def step(self, obs):\n        return {body}\n"
    pacing = "false" if case == "off" else "true"
    assert_a_bad_controller_ends_the_run(tmp_path, code, message, f"pacing = {pacing}\n", 2.0)


def test_pacing_a_cell_fmu_without_the_stimulus_inputs_is_refused_before_any_work(land_fmus, tmp_path):
    # a cell FMU without t_stim (one built before the inputs, or an imported model that is not paced; here
    # the mapping points the role at a name the FMU lacks) runs on its own clock, and pacing it is refused
    sets = {"simulation.duration_s": 0.2, "cell.mapping.t_stim": "no_such_input"}
    assert bc.run(PAPER_SCENARIOS["VS"], set=sets).complete
    with pytest.raises(ScenarioError) as err:
        bc.run(PAPER_SCENARIOS["VS"], set={**sets, "controller.pacing": True}, output=tmp_path / "out")
    text = str(err.value)
    assert "controller.pacing" in text and "has no t_stim" in text and "rebuild it" in text
    assert not (tmp_path / "out").exists()


def test_an_event_cannot_switch_pacing_and_export_refuses_it(tmp_path):
    from biobot_cosim.system.robot_export import export_robot_fmu
    from biobot_cosim.system.ssp_problems import export_problems

    (tmp_path / "ev.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "ev"\n[simulation]\nduration_s = 1.0\n'
        '[[events]]\nt_s = 0.5\nset = "controller.pacing"\nvalue = true\n'
    )
    # refused before the run (issue 36: it passed check and failed at its time)
    with pytest.raises(ScenarioError, match=r"controller.pacing = True at t = 0.5 s: pacing is set for the whole run"):
        bc.run(tmp_path / "ev.toml")
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["controller.pacing=true"])
    assert any("controller.pacing: true cannot be exported" in p for p in export_problems(sc))
    with pytest.raises(ScenarioError, match="controller.pacing: true cannot be exported"):
        export_robot_fmu(sc, tmp_path / "robot.fmu")
    assert not (tmp_path / "robot.fmu").exists()


def test_the_example_class_paces_the_normoxic_arm_faster_and_turns_tighter(tmp_path):
    # examples/controllers/pace_arms.py in the core field, started 90 deg off: the paper's law turns on about
    # 17 mm; pacing the normoxic arm at 0.75 s and the hypoxic one at 3 s, that arm off, on about 9 mm
    # (docs/navigation.md; the static version of this lever, studies/turning_pacing.toml, gives 8.99 mm)
    sets = {
        "simulation.duration_s": 20.0,
        "controller.law": "python",
        "controller.python": f"{PACE_ARMS}:PaceArms",
        "controller.pacing": True,
        "controller.rate": "beat",
        "controller.parameters.weak_gain": 0.0,
    }
    nav = REPO_ROOT / "scenarios" / "navigate" / "V_90.toml"
    paced = bc.run(nav, set=sets)
    paper = bc.run(nav, set={"simulation.duration_s": 20.0})
    assert paced.metadata["controller"]["pacing"]["period_s"] in ([0.75, 3.0], [3.0, 0.75])
    assert paced.metrics["heading_rate_deg_s"] > 2.0 * paper.metrics["heading_rate_deg_s"]


def test_the_pacer_starts_where_the_own_clock_is_for_any_phase_and_keeps_enough_stimuli():
    from biobot_cosim.cosim.controller import Steering
    from biobot_cosim.cosim.coupling import first_stimuli_s

    # a negative phase: the latest beat at or before 0 of a clock with phase -2 s and period 1.5 s is -0.5 s
    assert first_stimuli_s(1.5, -2.0) == pytest.approx((-0.5, -2.0))
    assert first_stimuli_s(1.5, 0.0) == (0.0, -1.5) and first_stimuli_s(1.5, 0.4) == pytest.approx((-1.1, -2.6))
    for off in (-2.0, -0.5, 0.0, 0.3):  # the beats counted at t = 0 are the own clock's (Steering.beats)
        p = Pacer(np.array([[1.5, off]] * 8), 0.33)
        own = Steering.__new__(Steering)
        own.pacer, own.beat_clocks = None, ((1.5, off), (1.5, off))
        assert p.beats(0.0)[0] == own.beats(0.0)[0]
    # a joint 2.6 s behind its J1 on a 0.5 s clock (closer than period_min_s): it still gets its stimuli
    p = Pacer(np.array([[0.5, 0.0], [0.5, 2.6]] + [[0.5, 0.0]] * 6), period_min_s=1.0)
    assert p.t_stim_s[1] == pytest.approx(-0.4)  # the J1 beat of -3.0 s reached J2 at -0.4 s
    for k in range(300):
        p.advance(k * 0.01, 0.01)
    assert p.t_stim_s[1] == pytest.approx(2.6) and p.t_stim_prev_s[1] == pytest.approx(2.1)


@pytest.mark.parametrize(
    "lines, said",
    [
        (
            "[cell.parameters]\nT_period = 8.0\n[controller]\npacing = true\n",
            "cell.parameters.T_period: T_period = 8 s is outside [controller.period_min_s = 0.33, period_max_s = 6]",
        ),
        (
            "[cell]\nhypoxia_force_drop = 0.3\nhypoxia_O2_normoxic = 0.2\nhypoxia_O2_hypoxic = 0.9\n",
            "cell.hypoxia_O2_hypoxic: 0.9 is above hypoxia_O2_normoxic = 0.2",
        ),
    ],
)
def test_settings_that_would_be_ignored_silently_are_refused_at_check(tmp_path, land_fmus, lines, said):
    # issue 36: a cell period the pacer cannot beat at, and inverted hypoxia thresholds (the hypoxia off)
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.errors import ScenarioError
    from biobot_cosim.paths import PAPER_SCENARIOS

    f = tmp_path / "odd.toml"
    f.write_text(f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "odd"\n{lines}')
    with pytest.raises(ScenarioError) as err:
        load_checked(f)
    assert said in str(err.value)
    f.write_text(
        f.read_text().replace("T_period = 8.0", "T_period = 1.5").replace("O2_hypoxic = 0.9", "O2_hypoxic = 0.2")
    )
    load_checked(f)  # inside the range, or equal thresholds (a documented step): taken


@pytest.mark.slow  # two runs of 8 s
def test_hilltwitch_paced_fast_stalls_the_papers_law_with_the_reason_and_runs_on_the_coulomb_law():
    # issue 36: HillTwitch paced by pace_arms.py failed "implicit step did not converge" at 6.9 s with no
    # why. The arm paced at 0.75 s slides its legs onto the paper law's branch of negative damping (the
    # blend of docs/mechanics.md): the message says so and names the way out, and the coulomb law runs it
    hill = {
        "cell.fmu": "builtin:HillTwitch",
        "cell.preset": "none",
        "cell.parameters": {},
        "controller.law": "python",
        "controller.python": f"{PACE_ARMS}:PaceArms",
        "controller.pacing": True,
        "simulation.duration_s": 8.0,
    }
    with pytest.warns(UserWarning):  # a failed run warns (issue 36)
        stalled = bc.run(PAPER_SCENARIOS["VG"], set=hill)
    assert (
        not stalled.complete and "negative damping" in stalled.message and 'friction.law = "coulomb"' in stalled.message
    )
    assert 6.0 < stalled.metrics["t_end_s"] < 8.0  # the stall, where the probe found it (6.946 s)
    coulomb = bc.run(PAPER_SCENARIOS["VG"], set={**hill, "friction.law": "coulomb"})
    assert coulomb.complete and coulomb.metrics["t_end_s"] == pytest.approx(8.0)


def test_a_shortest_period_below_the_communication_step_is_refused():
    # a second probe: period_min_s = 1e-4 with 2 ms steps was taken: a 1 ms commanded period fired 2505 stimuli
    # in 3 s and the run took four times its wall time
    with pytest.raises(ScenarioError, match=r"controller\.period_min_s: 0\.0001 s is below the communication step"):
        scenario.load(PAPER_SCENARIOS["VS"], ["controller.pacing=true", "controller.period_min_s=1e-4"])
