"""The recorded signals: declared once, the columns follow the robot's layout and each column holds
what its name says."""

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.cosim.recorder import signal_names
from biobot_cosim.mechanics.robot import RobotParameters, build_layout
from biobot_cosim.paths import PAPER_SCENARIOS


def test_columns_carry_units_and_follow_the_legs():
    names = signal_names(build_layout(RobotParameters()))
    assert names[0] == "t_s" and len(names) == len(set(names))
    assert sum(n.endswith("_Fn_N") for n in names) == 10  # 2 corners and 3 supports per arm
    fewer = signal_names(build_layout(RobotParameters(support_leg_x_m=(2.5e-3,))))
    assert sum(n.endswith("_Fn_N") for n in fewer) == 6
    assert "L_support0_Fn_N" in fewer and "L_support1_Fn_N" not in fewer


def test_a_robot_with_fewer_legs_records_each_leg_in_its_own_column(land_fmus):
    # one support per arm: 6 legs. Every leg's column must hold that leg's force (the row was once
    # built by position with ten leg columns, which misaligned everything after the legs)
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.5", "robot.support_leg_x_m=[2.5e-3]"])
    with CoSimulation(sc) as cs:
        r = cs.run()
        last = dict(zip(r.columns, r.data[-1], strict=True))
        legs = cs.mech.layout.legs
        fn = cs.mech.leg_normal_forces_N
        assert len(legs) == 6 and r.data.shape[1] == len(r.columns)
        for leg, f in zip(legs, fn, strict=True):
            assert last[f"{leg.name}_Fn_N"] == f
        assert last["rod_x_m"] == cs.mech.rod_position_m[0]
        assert last["R_J4_angle_rad"] == cs.mech.joint_angles_rad[-1]
    # and the legs still carry the weight between them
    assert np.sum(fn) == pytest.approx(RobotParameters().weight_N, rel=0.05)


@pytest.mark.parametrize("sets", [[], ["robot.support_leg_x_m=[2.5e-3]"]], ids=["paper robot", "six legs"])
def test_the_compiled_row_is_the_getters_row_at_every_step(land_fmus, sets):
    # the orchestrator gathers each row in one compiled call (gather_row, from each signal's plan);
    # the getters are the definition: every column equal at every step of a crawl, except the legs'
    # slip velocities, a product whose sum NumPy orders its own way (to rounding)
    pairs = []
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=2", "output.interval_s=0.002", *sets])
    with CoSimulation(sc) as cs:
        recorder, fast_row = cs.recorder, cs.recorder.row

        def both(state):
            pairs.append((fast_row(state), recorder.reference_row(state)))
            return pairs[-1][0]

        recorder.row = both
        cs.run(keep_rows=True)
    fast, ref = (np.array([p[i] for p in pairs]) for i in (0, 1))
    assert fast.shape == (1001, len(recorder.columns))
    slip = np.array([c.endswith("_v_fwd_m_s") for c in recorder.columns])
    np.testing.assert_array_equal(fast[:, ~slip], ref[:, ~slip])
    np.testing.assert_allclose(fast[:, slip], ref[:, slip], rtol=1e-12, atol=1e-18)
    assert np.max(np.abs(ref[:, slip])) > 1e-6  # the legs slip (um/s): the products are not all zero
    assert np.sum(np.ptp(ref, axis=0) > 0) > 0.8 * len(recorder.columns)  # most columns change as it crawls
