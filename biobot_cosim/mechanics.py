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

Inputs and outputs are SI (N.m, s, m, N); inside everything is in mm-mg-s (see robot_model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from . import implicit_step
from .errors import SimulationError
from .friction import (
    FrictionParameters,
    forward_friction_with_slope,
    lateral_friction_with_slope,
)
from .robot_model import FORCE_N, LENGTH_M, TORQUE_NM, VIRTUAL_JOINTS, RobotParameters, build_layout

N_BASE = len(VIRTUAL_JOINTS)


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
        robot: robot parameters.
        friction: friction coefficients.
        dt_s: physics step.
        gui: open PyBullet's GUI instead of DIRECT.
        newton_tol_m_s: Newton stops when the leg velocities change less than this.
    """

    def __init__(self, robot: RobotParameters | None = None, friction: FrictionParameters | None = None,
                 dt_s: float = 5e-4, gui: bool = False, newton_tol_m_s: float = 1e-9, max_newton: int = 30,
                 kinematics_every: int = 5, max_halvings: int = 4, friction_scheme: str = "implicit",
                 integrator: str = "bdf2"):
        self.robot = robot or RobotParameters()
        self.friction = friction or FrictionParameters()
        self.dt_s = float(dt_s)
        self.newton_tol = newton_tol_m_s / LENGTH_M
        self.max_newton = max_newton
        self.kinematics_every = int(kinematics_every)
        self.max_halvings = int(max_halvings)
        if friction_scheme not in ("implicit", "explicit"):
            raise ValueError(f"friction_scheme must be 'implicit' or 'explicit', not {friction_scheme!r}")
        # explicit: friction as a force from the velocities at the start of the step (the fine-step
        # reference of docs/mechanics.md; stable only below about 1e-5 s)
        self.explicit_friction = friction_scheme == "explicit"
        if integrator not in ("bdf2", "euler"):
            raise ValueError(f"integrator must be 'bdf2' or 'euler', not {integrator!r}")
        self.bdf2 = integrator == "bdf2"
        self.halvings = 0  # how often a step had to be split (reported in the run metadata)
        self.layout = build_layout(self.robot)
        self._client = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self._urdf_path = None
        try:
            self._build_world()
        except Exception:
            self.close()
            raise
        self.reset()

    # -- set-up ---------------------------------------------------------------------------
    def _build_world(self) -> None:
        import tempfile

        c = self._client
        c.resetSimulation()
        c.setGravity(0, 0, -self.robot.gravity_m_s2 / LENGTH_M)  # scaled units; acts through the bias forces
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(self.layout.urdf)
            self._urdf_path = fh.name
        self.body = c.loadURDF(self._urdf_path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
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
        c.setJointMotorControlArray(self.body, list(range(self.n_dof)), pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * self.n_dof)
        legs = self.layout.legs
        self._leg_links = sorted({self.link_index[leg.link] for leg in legs})
        self._leg_link_row = np.array([self._leg_links.index(self.link_index[leg.link]) for leg in legs])
        self._leg_local = np.array([leg.local_point_mm for leg in legs])
        r = self.robot
        self._k_c = r.contact_stiffness_N_m * LENGTH_M / FORCE_N
        self._b_c = r.contact_damping_N_s_m * LENGTH_M / FORCE_N
        self._w_c = r.contact_transition_width_m / LENGTH_M
        self._k_j = r.k_joint_N_m_rad / TORQUE_NM
        self._c_j = r.joint_damping_N_m_s_rad / TORQUE_NM
        self._k_stop = r.stop_stiffness_factor * self._k_j
        self._anterior = np.array([n in self.layout.anterior_joints for n in self.layout.joint_names])
        f = self.friction
        self._fric = dict(mu_s_fwd=f.mu_s_fwd, mu_k_fwd=f.mu_k_fwd, mu_s_bwd=f.mu_s_bwd, mu_k_bwd=f.mu_k_bwd,
                          v_s=f.v_s_m_s / LENGTH_M, v_reg=f.v_reg_m_s / LENGTH_M,
                          sigma=f.sigma_visc_N_s_m * LENGTH_M / FORCE_N)
        self._lat = dict(mu_lat=f.mu_lat, v_reg=f.v_reg_m_s / LENGTH_M, sigma=f.sigma_visc_N_s_m * LENGTH_M / FORCE_N)
        p = np.zeros(implicit_step.N_PARAMS)
        p[[implicit_step.K_C, implicit_step.B_C, implicit_step.W_C]] = self._k_c, self._b_c, self._w_c
        p[implicit_step.FWD:implicit_step.FWD + 7] = [self._fric[k] for k in
                                                      ("mu_s_fwd", "mu_k_fwd", "mu_s_bwd", "mu_k_bwd", "v_s", "v_reg",
                                                       "sigma")]
        p[implicit_step.LAT:implicit_step.LAT + 3] = [self._lat[k] for k in ("mu_lat", "v_reg", "sigma")]
        p[[implicit_step.K_J, implicit_step.C_J, implicit_step.K_STOP, implicit_step.STOP_ANGLE]] = (
            self._k_j, self._c_j, self._k_stop, r.stop_angle_rad)
        p[implicit_step.EXPLICIT_FRICTION] = 1.0 if self.explicit_friction else 0.0
        self._params = p

    def reset(self, settle_height_m: float | None = None) -> None:
        """Put the robot at rest at the origin, heading +x, legs at their static penetration."""
        n = self.n_dof
        self.q = np.zeros(n)
        self.qd = np.zeros(n)
        weight = self.robot.total_mass_kg * self.robot.gravity_m_s2
        # start at the static penetration of the corner legs (at most a leg radius: a very soft
        # contact then sinks on its own rather than starting far below the ground)
        sink = min((weight / 4 / self.robot.contact_stiffness_N_m) / LENGTH_M, self.robot.leg_radius_m / LENGTH_M)
        z0 = self.layout.rest_height_mm - sink
        if settle_height_m is not None:
            z0 = settle_height_m / LENGTH_M
        self.q[self.joint_index["base_z"]] = z0
        self.step_count = 0
        self.kinematics_version = 0
        self.tau_act = np.zeros(len(self._actuated))
        self.f_ext = np.zeros(3)
        self._bias_cache = None
        self._forget_history()
        self._sync()
        self._kinematics()
        self.leg_fn = np.zeros(len(self.layout.legs))
        self._work = np.zeros(2)  # [net, positive] actuator work in J

    def _sync(self) -> None:
        cid = self._client._client
        reset = pybullet.resetJointState
        for j in range(self.n_dof):
            reset(self.body, j, self.q[j], 0.0, physicsClientId=cid)

    # -- kinematics -----------------------------------------------------------------------
    def _kinematics(self) -> None:
        """M, the leg Jacobians (rows: forward, lateral, up per leg) and leg positions at q."""
        cid = self._client._client
        q = list(self.q)
        zeros = [0.0] * self.n_dof
        self.M = np.array(pybullet.calculateMassMatrix(self.body, q, physicsClientId=cid))
        self.M_inv = np.linalg.inv(self.M)  # reused by every step until the next refresh
        states = pybullet.getLinkStates(self.body, self._leg_links, computeForwardKinematics=1, physicsClientId=cid)
        jac_lin, jac_ang, frame_pos, frame_rot = [], [], [], []
        for link, st in zip(self._leg_links, states, strict=True):
            jl, ja = pybullet.calculateJacobian(self.body, link, [0.0, 0.0, 0.0], q, zeros, zeros,
                                                physicsClientId=cid)
            jac_lin.append(np.array(jl))
            jac_ang.append(np.array(ja))
            frame_pos.append(st[4])
            frame_rot.append(np.array(pybullet.getMatrixFromQuaternion(st[5])).reshape(3, 3))
        jl = np.array(jac_lin)[self._leg_link_row]  # (legs, 3, n)
        ja = np.array(jac_ang)[self._leg_link_row]
        rot = np.array(frame_rot)[self._leg_link_row]
        pts = np.array(frame_pos)[self._leg_link_row] + np.einsum("lij,lj->li", rot, self._leg_local)
        # calculateJacobian's localPosition is relative to the link (joint) frame, not the COM
        r = pts - np.array(frame_pos)[self._leg_link_row]
        # point Jacobian: v_p = v_o + w x r  ->  J_p = J_lin - r x J_ang (column by column)
        jp = jl - np.cross(r[:, :, None], ja, axis=1)
        yaw = self.q[self.joint_index["base_yaw"]]
        e_f = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        e_l = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        self.heading = yaw
        self.leg_pos = pts
        self.kinematics_version += 1  # leg_pos and heading change only here
        self.J_f = np.einsum("i,lin->ln", e_f, jp)
        self.J_l = np.einsum("i,lin->ln", e_l, jp)
        self.J_z = jp[:, 2, :]
        self.J_all = np.vstack([self.J_f, self.J_l, self.J_z])  # (3 legs, n): forward, lateral, up
        self.e_f, self.e_l = e_f, e_l
        # penetration below the ground z = 0 (the supports' points already sit `clearance` higher)
        self.depth = -pts[:, 2]

    def _bias(self) -> np.ndarray:
        """Coriolis/centrifugal + gravity generalised forces at (q, qd)."""
        zeros = [0.0] * self.n_dof
        return np.array(pybullet.calculateInverseDynamics(self.body, list(self.q), list(self.qd), zeros,
                                                          physicsClientId=self._client._client))

    # -- stepping -------------------------------------------------------------------------
    def set_joint_torques(self, torques_Nm) -> None:
        """Actuator torques [N.m] in the order [L_J1..L_J4, R_J1..R_J4], held until changed."""
        self.tau_act = np.asarray(torques_Nm, dtype=float) / TORQUE_NM

    def set_external_force(self, force_N) -> None:
        """A constant world-frame force [N] on the rod midpoint (for tests and studies)."""
        self.f_ext = np.asarray(force_N, dtype=float) / FORCE_N

    def _forget_history(self) -> None:
        """Drop the previous step (the next step is backward Euler): after a reset or uneven steps."""
        self._prev_q = np.zeros_like(self.q)
        self._prev_qd = np.zeros_like(self.q)
        self._prev_depth = np.zeros(len(self.layout.legs))
        self._has_prev = np.zeros(1, dtype=np.bool_)
        self._prev_dt = self.dt_s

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
        start = self.tau_act.copy()
        end = start if torques_end_Nm is None else np.asarray(torques_end_Nm, dtype=float) / TORQUE_NM
        done = 0
        while done < n_steps:
            if self.step_count % self.kinematics_every == 0 or self._bias_cache is None:
                self._bias_cache = self._bias()
            chunk = min(n_steps - done, self.kinematics_every - self.step_count % self.kinematics_every)
            if self.explicit_friction:  # the reference path: plain Python, one step at a time
                self.tau_act = start + (done + 0.5) / n_steps * (end - start)
                self._advance_implicit(self.dt_s, depth=0)
                k = 1
            else:
                tau_fixed = -self._bias_cache
                tau_fixed[self._base_xyz] += self.f_ext  # force at the body origin, along the prismatic axes
                k = implicit_step.run_steps(
                    chunk, self.dt_s, self.q, self.qd, self.depth, self._prev_q, self._prev_qd, self._prev_depth,
                    self._has_prev, self.M, self.M_inv, self.J_all, tau_fixed, start, end, float(done),
                    float(n_steps), self._actuated, self._anterior, self._params, self.newton_tol, self.max_newton,
                    TORQUE_NM, self._work, self.leg_fn, self.bdf2)
                if k > 0:
                    self._prev_dt = self.dt_s
                if k < chunk:  # that step stalled: take it in halves
                    self.step_count += k
                    done += k
                    self.tau_act = start + (done + 0.5) / n_steps * (end - start)
                    self._advance_implicit(self.dt_s, depth=0)
                    k = 1
            self.step_count += k
            done += k
            if self.step_count % self.kinematics_every == 0:  # also where the state is checked
                self._check_physical()
                self._sync()
                self._kinematics()
        self.tau_act = end

    def _check_physical(self) -> None:
        """Stop with a SimulationError once the state leaves any physical range: a leg far into the
        ground, a joint or the body tilted beyond 90 degrees, or a speed above 1 m/s."""
        angles = np.abs(self.q[self._angles])
        speed = float(np.max(np.abs(self.qd[self._base_xyz])))
        depth = float(np.max(self.depth))
        if (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.qd)) and depth < 20 * self.layout.rest_height_mm
                and np.max(angles) < 0.5 * np.pi and speed < 1.0 / LENGTH_M):
            return
        worst = int(np.argmax(angles))
        raise SimulationError("mechanics diverged", t_s=self.t_s, participant="mechanics",
                              last_values={"max_leg_depth_m": depth * LENGTH_M,
                                           f"{self._angle_names[worst]}_rad": float(self.q[self._angles][worst]),
                                           "max_body_speed_m_s": speed * LENGTH_M})

    def _advance_implicit(self, dt: float, depth: int) -> None:
        """One step of dt in Python; where Newton stalls, two steps of dt/2 instead (up to 1/16).

        Used for stalled steps and the explicit-friction reference; ``implicit_step.run_steps`` is the
        same arithmetic compiled. BDF2 when the previous step had the same length (second order,
        L-stable), else backward Euler: the end-of-step state is  x' = x_base + h u,  with
        BE: x_base = x, h = dt; BDF2: x_base = (4 x - x_prev) / 3, h = 2 dt / 3 (x = q, qd, depths).
        """
        if self.bdf2 and self._has_prev[0] and self._prev_dt == dt:
            self._q_base = (4 * self.q - self._prev_q) / 3
            qd_base = (4 * self.qd - self._prev_qd) / 3
            self._depth_base = (4 * self.depth - self._prev_depth) / 3
            h = 2 * dt / 3
        else:
            self._q_base, qd_base, self._depth_base, h = self.q, self.qd, self.depth, dt
        tau = -self._bias_cache
        tau[self._actuated] += self.tau_act
        tau[self._base_xyz] += self.f_ext  # force at the body origin = along the three prismatic axes
        if self.explicit_friction:
            vf, vl = self.J_f @ self.qd, self.J_l @ self.qd
            tau += self.J_f.T @ forward_friction_with_slope(vf, self.leg_fn, **self._fric)[0]
            tau += self.J_l.T @ lateral_friction_with_slope(vl, self.leg_fn, **self._lat)[0]
        qd_star = qd_base + h * (self.M_inv @ tau)
        u, fn, info = self._solve_implicit(qd_star, h)
        if u is None:
            if depth >= self.max_halvings:  # an unconverged step is a wrong step: say so
                raise SimulationError(f"implicit step did not converge (dt = {dt:.3g} s after {depth} halvings)",
                                      t_s=self.t_s, participant="mechanics", last_values=info)
            self.halvings += 1
            self._has_prev[0] = False
            self._advance_implicit(0.5 * dt, depth + 1)
            self._advance_implicit(0.5 * dt, depth + 1)
            self._has_prev[0] = False  # the step history is no longer uniform
            return
        self.leg_fn[:] = fn
        power = float(np.dot(self.tau_act, u[self._actuated])) * TORQUE_NM
        self._work += (power * dt, max(power, 0.0) * dt)
        self._prev_q, self._prev_qd, self._prev_depth = self.q, self.qd, self.depth
        self._has_prev[0] = True
        self._prev_dt = dt
        self.qd = u
        self.q = self._q_base + h * u
        # M and J are refreshed every few steps; the contact depths must follow every step
        self.depth = self._depth_base - h * (self.J_z @ u)

    def _solve_implicit(self, qd_star: np.ndarray, h: float):
        """Newton on M (u - qd*) = h g(u) (compiled, implicit_step.solve): (u, F_n, info) or (None, None, info)."""
        # start from the last velocity, not qd*: qd* carries the full gravity kick (about 10 mm/s per
        # ms) that the contacts cancel, and from there Newton crawls through the saturated tanh
        ok, u, fn, norm = implicit_step.solve(self.qd, qd_star, h, self.M, self.J_all, self._depth_base,
                                              self._q_base[self._actuated], self._actuated, self._anterior,
                                              self._params, self.newton_tol, self.max_newton)
        return (u, fn, {}) if ok else (None, None, {"residual": float(norm)})

    # -- outputs (SI) -------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.step_count * self.dt_s

    @property
    def joint_angles_rad(self) -> np.ndarray:
        return self.q[self._actuated].copy()

    @property
    def joint_rates_rad_s(self) -> np.ndarray:
        return self.qd[self._actuated].copy()

    @property
    def rod_position_m(self) -> np.ndarray:
        return self.q[self._base_xyz] * LENGTH_M

    @property
    def leg_velocities_m_s(self) -> np.ndarray:
        return np.stack([self.J_f @ self.qd, self.J_l @ self.qd, self.J_z @ self.qd], axis=1) * LENGTH_M

    def state(self) -> MechanicsState:
        return MechanicsState(self.t_s, self.joint_angles_rad, self.joint_rates_rad_s, self.rod_position_m,
                              float(self.heading), self.leg_pos * LENGTH_M, self.leg_velocities_m_s,
                              self.leg_fn * FORCE_N, self.work, self.positive_work)

    @property
    def work(self) -> float:
        """Net actuator work [J] since the reset."""
        return float(self._work[0])

    @property
    def positive_work(self) -> float:
        """Positive actuator work [J] since the reset (the basis of power and cost of transport)."""
        return float(self._work[1])

    def close(self) -> None:
        import os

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
