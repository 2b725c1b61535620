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
