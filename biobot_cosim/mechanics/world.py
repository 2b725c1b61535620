"""The H-robot's mechanics: PyBullet multibody dynamics with implicit contact, friction and
joint elasticity.

Owns one PyBullet client (DIRECT unless a GUI is asked for), the robot built from
``RobotParameters``, and the time stepping. PyBullet supplies the rigid-body dynamics: the mass
matrix M(q), the bias forces (Coriolis + gravity, by its inverse dynamics), the contact-point
Jacobians and the forward kinematics. The stiff force elements (leg normal contact, the
Armstrong-Helouvry friction, joint springs/dampers and the mechanical stop) are integrated
implicitly: each step solves

    M (u - qd*) = dt g(u),   qd* = qd + dt M^-1 (tau_act + f_ext - bias),   q' = q + dt u

for the new generalised velocity u by Newton's method, g being the generalised force of those
elements evaluated at the end of the step. This is the full (not per-leg) implicit scheme: the
coupling of the legs through the body enters via J M^-1 J^T. See docs/mechanics.md.

Inputs and outputs are SI (N.m, s, m, N); inside everything is in mm-mg-s (``units``).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError
from . import implicit_step
from .bullet import connect, pybullet
from .force_laws import FrictionParameters, pack_force_laws
from .leg_kinematics import forward_kinematics, leg_points_and_jacobian, state_in_range
from .robot import SIDES, VIRTUAL_JOINTS, RobotParameters, build_layout
from .units import FORCE_N, LENGTH_M, TORQUE_NM

N_BASE = len(VIRTUAL_JOINTS)
FRICTION_SCHEMES = ("implicit", "explicit")


@dataclass
class MechanicsState:
    """A snapshot in SI units."""

    t_s: float
    joint_angles_rad: np.ndarray
    joint_rates_rad_s: np.ndarray
    rod_position_m: np.ndarray
    heading_rad: float
    leg_positions_m: np.ndarray
    leg_velocities_m_s: np.ndarray
    leg_normal_forces_N: np.ndarray
    work_J: float
    positive_work_J: float


class Mechanics:
    """The robot in its own PyBullet world.

    Args:
        robot: robot parameters (default: the paper's robot).
        friction: friction coefficients (default: the paper's).
        dt_s: physics step [s].
        kinematics_every: the legs' positions and Jacobians are refreshed every this many steps.
        mass_matrix_every: M, its inverse and the bias forces every this many (a whole multiple of
            kinematics_every; they change far more slowly than the contact geometry: docs/numerical-checks.md).
        gui: open PyBullet's GUI instead of DIRECT.
        newton_tol_m_s: Newton stops when the leg velocities change less than this.
        max_newton: Newton iterations before a step counts as stalled (default: 30 for the paper's
            law, 100 for the coulomb law, whose count includes the refreshes of its held normal forces
            and whose hardest steps, a leg landing hard, take 30-60: docs/mechanics.md).
        max_halvings: a stalled step is split in halves, at most this many times.
        friction_scheme: "implicit", or "explicit" (the paper's law as a force from the start of the step:
            the fine-step reference of docs/mechanics.md, stable only below about 1e-5 s).
        normal_force_rtol: the coulomb law's solve: the normal forces its friction is held at count as
            those of the solution within this fraction of the largest (docs/mechanics.md).
        leg_friction_scale: per leg (by name, ``layout.legs``) a multiplier on all its friction coefficients
            (a drawn device, docs/variability.md); a leg not named: 1.
        arm_stiffness_scale: per arm ("L", "R") a multiplier on its joints' stiffness and stop stiffness.
    """

    def __init__(
        self,
        robot: RobotParameters | None = None,
        friction: FrictionParameters | None = None,
        *,
        dt_s: float,
        kinematics_every: int,
        mass_matrix_every: int | None = None,
        gui: bool = False,
        newton_tol_m_s: float = 1e-9,
        max_newton: int | None = None,
        max_halvings: int = 4,
        friction_scheme: str = "implicit",
        normal_force_rtol: float = 1e-4,
        leg_friction_scale: dict[str, float] | None = None,
        arm_stiffness_scale: dict[str, float] | None = None,
    ):
        self.robot = robot or RobotParameters()
        self.friction = friction or FrictionParameters()
        self.dt_s = float(dt_s)
        self.newton_tol = newton_tol_m_s / LENGTH_M
        self.max_newton = max_newton or (100 if self.friction.law == "coulomb" else 30)
        self.kinematics_every = int(kinematics_every)
        self.mass_matrix_every = int(mass_matrix_every or kinematics_every)
        if self.mass_matrix_every % self.kinematics_every:
            raise ValueError(
                f"mass_matrix_every ({self.mass_matrix_every}) must be a whole multiple of "
                f"kinematics_every ({self.kinematics_every})"
            )
        self.max_halvings = int(max_halvings)
        self.normal_force_rtol = float(normal_force_rtol)
        if friction_scheme not in FRICTION_SCHEMES:
            raise ValueError(f"friction_scheme must be one of {', '.join(FRICTION_SCHEMES)}, not {friction_scheme!r}")
        if friction_scheme == "explicit" and self.friction.law != "paper":
            raise ValueError("friction_scheme 'explicit' is the paper law's fine-step reference (docs/mechanics.md)")
        self.halvings = 0  # how often a step had to be split (reported in the run metadata)
        self.timings_s = {"kinematics_s": 0.0, "mass_matrix_s": 0.0}  # wall time of the refreshes
        self.layout = build_layout(self.robot)
        self.leg_friction_scale = self._scales(leg_friction_scale, [leg.name for leg in self.layout.legs], "leg")
        arms = self._scales(arm_stiffness_scale, list(SIDES), "arm")
        self.joint_stiffness_scale = np.array([arms[SIDES.index(name[0])] for name in self.layout.joint_names])
        self._params = pack_force_laws(self.robot, self.friction, explicit_friction=friction_scheme == "explicit")
        self._client = connect(gui)
        self._urdf_path = None
        try:
            self._build_world()
        except Exception:
            self.close()
            raise
        self.reset()

    @staticmethod
    def _scales(given: dict[str, float] | None, names: list[str], what: str) -> np.ndarray:
        unknown = sorted(set(given or {}) - set(names))
        if unknown:
            raise ValueError(f"{what} {unknown[0]!r} is not one of this robot's: {', '.join(names)}")
        out = np.array([float((given or {}).get(n, 1.0)) for n in names])
        if not np.all(np.isfinite(out) & (out > 0)):
            raise ValueError(f"a {what} multiplier must be a finite number > 0: {dict(zip(names, out, strict=True))}")
        return out

    # -- set-up ---------------------------------------------------------------------------
    def _build_world(self) -> None:
        c = self._client
        c.resetSimulation()
        c.setGravity(0, 0, -self.robot.gravity_m_s2 / LENGTH_M)  # scaled units; acts through the bias forces
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(self.layout.urdf)
            self._urdf_path = fh.name
        try:  # PyBullet reads the file as it loads it: gone at once, nothing left if the process is killed later
            self.body = c.loadURDF(self._urdf_path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(self._urdf_path)
            self._urdf_path = None
        self.joint_index = {c.getJointInfo(self.body, j)[1].decode(): j for j in range(c.getNumJoints(self.body))}
        self.link_index = {c.getJointInfo(self.body, j)[12].decode(): j for j in range(c.getNumJoints(self.body))}
        self.n_dof = len(self.joint_index)
        order = list(VIRTUAL_JOINTS) + self.layout.joint_names
        if sorted(self.joint_index.values()) != sorted(self.joint_index[n] for n in order):
            raise RuntimeError("unexpected joint set in the generated URDF")
        # generalised coordinates in PyBullet's joint order; our views index into them by name
        self._dof = np.array([self.joint_index[n] for n in order])
        self._actuated = np.array([self.joint_index[n] for n in self.layout.joint_names])
        self._base_xyz = np.array([self.joint_index[n] for n in VIRTUAL_JOINTS[:3]])
        # the angles checked for a physical range: body pitch and roll, and the actuated joints
        self._angle_names = ["base_pitch", "base_roll", *self.layout.joint_names]
        self._angles = np.array([self.joint_index[n] for n in self._angle_names])
        for j in range(-1, self.n_dof):
            c.changeDynamics(self.body, j, linearDamping=0, angularDamping=0, jointDamping=0)
        c.setJointMotorControlArray(
            self.body, list(range(self.n_dof)), pybullet.VELOCITY_CONTROL, forces=[0.0] * self.n_dof
        )
        legs = self.layout.legs
        self._leg_link = np.array([self.link_index[leg.link] for leg in legs])
        self._leg_local = np.array([leg.local_point_mm for leg in legs])
        # the kinematic tree, for the legs' Jacobians (leg_kinematics): parent, axis and type of each joint
        infos = [c.getJointInfo(self.body, j) for j in range(self.n_dof)]
        self._parent = np.array([info[16] for info in infos])
        self._axis_local = np.array([info[13] for info in infos], dtype=float)
        self._revolute = np.array([info[2] == pybullet.JOINT_REVOLUTE for info in infos])
        self._origin = np.array([self.layout.joint_origins_mm[info[1].decode()] for info in infos])
        self._anterior = np.array([n in self.layout.anterior_joints for n in self.layout.joint_names])
        self._arm_joints = np.array([[self.joint_index[f"{s}_J{k}"] for k in range(1, 5)] for s in SIDES])
        # arm_points_m in three array operations: per arm the frames of J1, J1..J4, J4, the two tips moved
        # along their segment's x axis (rear: -L, front: +L)
        self._arm_point_frames = self._arm_joints[:, [0, 0, 1, 2, 3, 3]].ravel()
        self._arm_tip_rows = np.array([0, 5, 6, 11])
        self._arm_tip_offsets = np.array([-1.0, 1.0, -1.0, 1.0])[:, None] * (self.robot.segment_length_m / LENGTH_M)
        self._joints_ix = np.concatenate([self._actuated, self._anterior.astype(np.int64)])
        solver = [self.newton_tol, self.max_newton, TORQUE_NM, self.normal_force_rtol]  # implicit_step.TOL, ...
        # then implicit_step.LEG_SCALE: each leg's friction multiplier, each actuated joint's stiffness multiplier
        self._params = np.concatenate([self._params, solver, self.leg_friction_scale, self.joint_stiffness_scale])
        # the state the compiled step changes in place; q, qd, ... are views into it
        self._x = np.zeros(implicit_step.state_size(self.n_dof, len(legs)))
        for name, view in implicit_step.state_views(self._x, self.n_dof, len(legs)).items():
            setattr(self, name if name in ("q", "qd", "depth", "leg_fn") else f"_{name}", view)
        self._all_joints = list(range(self.n_dof))
        self._ramp = np.zeros((2, len(self._actuated)))  # the actuator torques at the start and end of advance
        # what a step reads of the model: M, M^-1 and the stacked leg Jacobian (implicit_step.run_steps)
        self._K = np.zeros((2 * self.n_dof + 3 * len(legs), self.n_dof))

    def reset(self, heading_rad: float = 0.0) -> None:
        """Put the robot at rest at the origin, heading ``heading_rad`` from +x (towards +y), legs at
        their static penetration."""
        self._x[:] = 0.0
        self.q[self.joint_index["base_yaw"]] = heading_rad
        # start at the static penetration of the corner legs (at most a leg radius: a very soft
        # contact then sinks on its own rather than starting far below the ground)
        sink = min(self.robot.weight_N / 4 / self.robot.contact_stiffness_N_m, self.robot.leg_radius_m) / LENGTH_M
        self.q[self.joint_index["base_z"]] = self.layout.rest_height_mm - sink
        self.step_count = 0
        self.kinematics_version = 0
        self.tau_act = np.zeros(len(self._actuated))
        self.f_ext = np.zeros(3)
        self._sync()
        self._mass_matrix()
        self._kinematics()

    def _sync(self) -> None:
        """PyBullet's joint positions to q (the link frames of getLinkStates follow them)."""
        pybullet.resetJointStatesMultiDof(
            self.body, self._all_joints, [[v] for v in self.q], physicsClientId=self._client._client
        )

    # -- kinematics -----------------------------------------------------------------------
    def _mass_matrix(self) -> None:
        """M and its inverse at q, and the bias forces at (q, qd) with the external force: what every step
        until the next refresh reuses."""
        cid = self._client._client
        n = self.n_dof
        self.M = np.array(pybullet.calculateMassMatrix(self.body, list(self.q), physicsClientId=cid))
        self.M_inv = np.linalg.inv(self.M)
        self._K[:n], self._K[n : 2 * n] = self.M, self.M_inv
        self._bias_cache = self._bias()
        self._tau_fixed = -self._bias_cache
        self._tau_fixed[self._base_xyz] += self.f_ext  # at the body origin, along the prismatic axes

    def _kinematics(self) -> None:
        """The leg positions and Jacobians (rows: forward, lateral, up per leg) at q, from the joint
        table (leg_kinematics); M and M^-1 come from the last mass-matrix refresh."""
        n, n_leg = self.n_dof, len(self.layout.legs)
        K = self._K
        frame_pos, frame_rot = forward_kinematics(self.q, self._parent, self._origin, self._axis_local, self._revolute)
        yaw = self.q[self.joint_index["base_yaw"]]
        pts = leg_points_and_jacobian(
            frame_pos,
            frame_rot,
            self._parent,
            self._axis_local,
            self._revolute,
            self._leg_link,
            self._leg_local,
            yaw,
            K[2 * n :],
        )
        self.J_all = K[2 * n :]
        self.J_f, self.J_l, self.J_z = self.J_all[:n_leg], self.J_all[n_leg : 2 * n_leg], self.J_all[2 * n_leg :]
        self.heading = yaw
        self.leg_pos = pts
        self._frames = (frame_pos, frame_rot)
        self.kinematics_version += 1  # leg_pos and heading change only here
        # penetration below the ground z = 0 (the supports' points already sit `clearance` higher)
        self.depth[:] = -pts[:, 2]

    def _bias(self) -> np.ndarray:
        """Coriolis/centrifugal + gravity generalised forces at (q, qd)."""
        zeros = [0.0] * self.n_dof
        return np.array(
            pybullet.calculateInverseDynamics(
                self.body, list(self.q), list(self.qd), zeros, physicsClientId=self._client._client
            )
        )

    # -- stepping -------------------------------------------------------------------------
    def set_joint_torques(self, torques_Nm) -> None:
        """Actuator torques [N.m] in the order [L_J1..L_J4, R_J1..R_J4], held until changed."""
        self.tau_act = np.asarray(torques_Nm, dtype=float) / TORQUE_NM

    def set_external_force(self, force_N) -> None:
        """A constant world-frame force [N] on the rod midpoint (for tests and studies)."""
        self.f_ext = np.asarray(force_N, dtype=float) / FORCE_N
        self._tau_fixed = -self._bias_cache
        self._tau_fixed[self._base_xyz] += self.f_ext

    def step(self) -> None:
        """Advance one physics step with the current torques."""
        self.advance(1)

    def advance(self, n_steps: int, torques_end_Nm=None) -> None:
        """Advance ``n_steps`` physics steps.

        Args:
            n_steps: whole physics steps.
            torques_end_Nm: if given, the torques ramp linearly from the current ones to these over
                the interval (each step takes the value at its midpoint) and are held afterwards;
                otherwise the current torques are held.
        """
        start = self.tau_act
        end = start if torques_end_Nm is None else np.asarray(torques_end_Nm, dtype=float) / TORQUE_NM
        ramp = self._ramp
        ramp[0], ramp[1] = start, end
        done = 0
        every = self.kinematics_every
        while done < n_steps:
            chunk = min(n_steps - done, every - self.step_count % every)
            k = implicit_step.run_steps(
                chunk,
                self.dt_s,
                self._x,
                self._K,
                self._joints_ix,
                self._params,
                self._tau_fixed,
                ramp,
                float(done),
                float(n_steps),
            )
            if k < chunk:  # that step stalled: take it in halves
                tau_act = start + (done + k + 0.5) / n_steps * (end - start)
                self._split_step(self.dt_s, tau_act, depth=1)
                k += 1
            self.step_count += k
            done += k
            if self.step_count % every == 0:  # also where the state is checked
                t0 = time.perf_counter()
                self._check_physical()
                if self.step_count % self.mass_matrix_every == 0:
                    self._sync()  # PyBullet's own state follows (for its GUI); its calculations take q
                    self._mass_matrix()
                    t1 = time.perf_counter()
                    self.timings_s["mass_matrix_s"] += t1 - t0
                    t0 = t1
                self._kinematics()
                self.timings_s["kinematics_s"] += time.perf_counter() - t0
        self.tau_act = end

    def _split_step(self, dt: float, tau_act: np.ndarray, depth: int) -> None:
        """A stalled step of dt taken as two of dt/2, each split again where it stalls (``max_halvings``
        deep). Backward Euler after a split (the step history is no longer uniform)."""
        self.halvings += 1
        self._has_prev[0] = 0.0
        for _ in range(2):
            ok, norm = implicit_step.step(
                0.5 * dt,
                self._has_prev[0] > 0.5,
                self._x,
                self._K,
                self._joints_ix,
                self._params,
                self._tau_fixed,
                tau_act,
            )
            if ok:
                self._has_prev[0] = 1.0
            elif depth >= self.max_halvings:  # an unconverged step is a wrong step: say so
                why = ""
                if (
                    self.friction.law == "paper"
                ):  # the stall of its blend (docs/mechanics.md), which the other law lacks
                    why = (
                        ": the paper's friction law has a branch of negative damping where a leg slides fast "
                        '(docs/mechanics.md); friction.law = "coulomb" has none, and a smaller '
                        "simulation.dt_physics_s may pass it"
                    )
                raise SimulationError(
                    f"implicit step did not converge (dt = {0.5 * dt:.3g} s after {depth} halvings){why}",
                    t_s=self.t_s,
                    participant="mechanics",
                    last_values={"residual": float(norm)},
                )
            else:
                self._split_step(0.5 * dt, tau_act, depth + 1)
        self._has_prev[0] = 0.0

    def _check_physical(self) -> None:
        """Stop with a SimulationError once the state leaves any physical range: a leg far into the
        ground, a joint or the body tilted beyond 90 degrees, or a speed above 1 m/s."""
        if state_in_range(
            self.q,
            self.qd,
            self.depth,
            self._angles,
            self._base_xyz,
            20 * self.layout.rest_height_mm,
            0.5 * np.pi,
            1.0 / LENGTH_M,
        ):
            return
        angles = np.abs(self.q[self._angles])
        speed = float(np.max(np.abs(self.qd[self._base_xyz])))
        depth = float(np.max(self.depth))
        worst = int(np.argmax(angles))
        raise SimulationError(
            "mechanics diverged",
            t_s=self.t_s,
            participant="mechanics",
            last_values={
                "max_leg_depth_m": depth * LENGTH_M,
                f"{self._angle_names[worst]}_rad": float(self.q[self._angles][worst]),
                "max_body_speed_m_s": speed * LENGTH_M,
            },
        )

    def show(self) -> None:
        """Move the bodies of a GUI connection to the current state and the camera onto the rod."""
        self._sync()
        x, y, z = self.q[self._base_xyz]
        self._client.resetDebugVisualizerCamera(
            cameraDistance=12.0,
            cameraYaw=math.degrees(self.heading) - 90.0,
            cameraPitch=-35.0,
            cameraTargetPosition=[x, y, z],
        )

    # -- outputs (SI) -------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.step_count * self.dt_s

    @property
    def joint_angles_rad(self) -> np.ndarray:
        return self.q[self._actuated]  # indexing by an array makes a copy

    @property
    def joint_rates_rad_s(self) -> np.ndarray:
        return self.qd[self._actuated]

    @property
    def rod_position_m(self) -> np.ndarray:
        return self.q[self._base_xyz] * LENGTH_M

    @property
    def leg_positions_m(self) -> np.ndarray:
        """Contact points of the legs (at the last kinematics refresh), world frame."""
        return self.leg_pos * LENGTH_M

    @property
    def arm_points_m(self) -> np.ndarray:
        """(2, 6, 3): per arm (left, right), world points from the rear tip through J1..J4 to the front
        tip (at the last kinematics refresh): what a drawing of the arms needs."""
        pos, rot = self._frames
        out = pos[self._arm_point_frames]
        tips = self._arm_point_frames[self._arm_tip_rows]
        out[self._arm_tip_rows] += self._arm_tip_offsets * rot[tips, :, 0]  # each segment's own x axis
        return (out * LENGTH_M).reshape(2, 6, 3)

    @property
    def leg_normal_forces_N(self) -> np.ndarray:
        return self.leg_fn * FORCE_N

    @property
    def leg_forward_velocities_m_s(self) -> np.ndarray:
        """Slip velocity of each leg along the body's forward axis."""
        return (self.J_f @ self.qd) * LENGTH_M

    @property
    def leg_velocities_m_s(self) -> np.ndarray:
        return np.stack([self.J_f @ self.qd, self.J_l @ self.qd, self.J_z @ self.qd], axis=1) * LENGTH_M

    def state(self) -> MechanicsState:
        return MechanicsState(
            self.t_s,
            self.joint_angles_rad,
            self.joint_rates_rad_s,
            self.rod_position_m,
            float(self.heading),
            self.leg_positions_m,
            self.leg_velocities_m_s,
            self.leg_normal_forces_N,
            self.work,
            self.positive_work,
        )

    @property
    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (n, 3) and orientation (n, 3, 3) of every link frame [model units], at the last
        kinematics refresh (new arrays at each refresh)."""
        return self._frames

    def row_sources(self) -> dict:
        """Where the recorded mechanics signals are, for a compiled gather of a row (cosim/recorder.py):
        ``x`` (the state, updated in place), ``K`` (the model: rows from ``jacobian_row0`` are the legs'
        Jacobian, forward rows first), ``at`` (the positions in ``x`` of q, qd, the works and the leg
        normal forces), ``base_xyz`` and ``actuated`` (coordinates), and per arm point (rear tip, J1..J4,
        front tip of each arm) its link frame ``arm_frames`` and its offset along the frame's x axis
        ``arm_offsets`` [model units]; ``leg_pos`` and ``frames`` are new at each refresh."""
        offsets = np.zeros(len(self._arm_point_frames))
        offsets[self._arm_tip_rows] = self._arm_tip_offsets[:, 0]
        return {
            "x": self._x,
            "K": self._K,
            "jacobian_row0": 2 * self.n_dof,
            "at": implicit_step.state_views(np.arange(len(self._x)), self.n_dof, len(self.layout.legs)),
            "base_xyz": self._base_xyz,
            "actuated": self._actuated,
            "arm_frames": self._arm_point_frames,
            "arm_offsets": offsets,
        }

    def packed_outputs(self, legs: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(state, index, scale): rod x, rod y, the net, positive and absolute work and the normal forces
        of ``legs`` are ``state[index] * scale`` in SI at any time (the state is updated in place): what
        an observer of every step gathers in one ``np.take``."""
        at = implicit_step.state_views(np.arange(len(self._x)), self.n_dof, len(self.layout.legs))  # positions
        legs = np.asarray(legs, dtype=int)
        index = np.concatenate([at["q"][self._base_xyz[:2]], at["work"], at["leg_fn"][legs]])
        scale = np.concatenate([[LENGTH_M, LENGTH_M], [1.0, 1.0, 1.0], np.full(len(legs), FORCE_N)])
        return self._x, index, scale

    @property
    def work(self) -> float:
        """Net actuator work [J] since the reset."""
        return float(self._work[0])

    @property
    def positive_work(self) -> float:
        """Positive actuator work [J] since the reset: the positive part of the summed joint power."""
        return float(self._work[1])

    @property
    def absolute_work(self) -> float:
        """Absolute actuator work [J] since the reset: each joint's |tau omega|, summed (the paper's
        power and cost of transport)."""
        return float(self._work[2])

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            finally:
                self._client = None
        if self._urdf_path and os.path.exists(self._urdf_path):
            os.unlink(self._urdf_path)

    def __enter__(self) -> Mechanics:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
