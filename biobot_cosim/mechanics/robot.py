"""The H-robot's parameter set and its URDF, generated from parameters.

Owns geometry, masses, joint stiffness and damping, leg positions, support clearance and the
anterior mechanical stop (SI units in names, each with its range and meaning), and the leg and
joint tables of the generated robot. It does not simulate.

Frames: x forward (the arms' long axis, rear to front), y to the left, z up. The rod lies
along y at the arms' midpoints; the left arm's centre line is at y = +arm_spacing/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from .units import LENGTH_M, MASS_KG

JOINT_NAMES = ("J1", "J2", "J3", "J4")  # rear to front
SIDES = ("L", "R")
JOINT_IDS = tuple(f"{s}_{j}" for s in SIDES for j in JOINT_NAMES)
VIRTUAL_JOINTS = ("base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll")


def _as_tuple(value):
    return tuple(value) if isinstance(value, list) else value


FloatTuple = Annotated[tuple[float, ...], BeforeValidator(_as_tuple)]
FloatPair = Annotated[tuple[float, float], BeforeValidator(_as_tuple)]

# strict: a TOML string or boolean is never taken for a number; NaN and infinities are refused
PARAMETER_CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid", frozen=True)


class RobotParameters(BaseModel):
    """Everything that defines the robot (paper Table 1; choices documented in docs/modelling-choices.md)."""

    model_config = PARAMETER_CONFIG

    arm_length_m: float = Field(5e-3, gt=0, le=0.1, description="length of each silicone arm")
    arm_width_m: float = Field(1e-3, gt=0, le=0.01, description="width of each arm")
    arm_thickness_m: float = Field(1e-3, gt=0, le=0.01, description="thickness of each arm")
    n_segments: Literal[5] = Field(5, description="rigid segments per arm (the joint layout J1..J4 needs 5)")
    arm_density_kg_m3: float = Field(1070.0, gt=0, le=1e5, description="arm density (Ecoflex 00-30)")
    E_Pa: float = Field(55e3, gt=0, le=1e12, description="Young's modulus of the arms (joint stiffness E I / L)")
    rod_length_m: float = Field(3e-3, gt=0, le=0.1, description="length of the gold crossbar")
    rod_radius_m: float = Field(25e-6, gt=0, le=0.01, description="radius of the crossbar")
    rod_density_kg_m3: float = Field(19300.0, gt=0, le=1e5, description="crossbar density (gold)")
    arm_spacing_m: float = Field(
        3e-3, gt=0, le=0.1, description="distance between the arm centre lines (from the steering numbers)"
    )
    leg_radius_m: float = Field(150e-6, gt=0, le=0.01, description="radius of the hemispherical legs")
    corner_leg_x_m: FloatPair = Field(
        (1e-3, 4e-3), description="rear and front corner legs, from the rear end of the arm"
    )
    corner_leg_attachment: Literal["inner", "outer"] = Field(
        "outer",
        description="a corner leg on a joint (1 and 4 mm are J1 and J4) belongs to the segment on "
        "the body's side (inner) or on the tip's side (outer)",
    )
    support_leg_x_m: FloatTuple = Field(
        (2.0e-3, 2.5e-3, 3.0e-3), description="support legs on the middle segment, from the rear end"
    )
    support_clearance_m: float = Field(
        5e-6,
        ge=0,
        le=0.01,
        description="how much higher the supports sit than the corner legs "
        "(5 um < the 13 um static penetration: they carry load)",
    )
    joint_damping_N_m_s_rad: float = Field(
        2.29e-10, ge=0, le=1.0, description="joint damping (the paper's printed value, not 0.05 k)"
    )
    joint_stiffness_N_m_rad: float | None = Field(None, gt=0, le=1.0, description="joint stiffness; unset: E I / L_seg")
    stop_angle_rad: float = Field(
        0.08, gt=0, lt=math.pi / 2, description="anterior joints: ventral flexion limit of the mechanical stop"
    )
    stop_stiffness_factor: float = Field(
        10.0, ge=0, le=1e6, description="stop stiffness as a multiple of the joint stiffness"
    )
    contact_stiffness_N_m: float = Field(2.0, gt=0, le=1e6, description="leg contact penalty stiffness k_c")
    contact_damping_N_s_m: float = Field(0.5, ge=0, le=1e6, description="leg contact damping b")
    contact_transition_width_m: float = Field(
        1e-6, ge=0, le=1e-3, description="s(d, w): the penalty force ramps in over this depth"
    )
    gravity_m_s2: float = Field(9.81, ge=0, le=100.0, description="gravitational acceleration")

    @model_validator(mode="after")
    def _legs_on_the_arm(self):
        problems = []
        rear, front = self.corner_leg_x_m
        mid = 0.5 * self.arm_length_m
        if not 0 <= rear < mid < front <= self.arm_length_m:
            problems.append(
                f"corner_leg_x_m: {list(self.corner_leg_x_m)} must be one rear leg and one front leg "
                f"on the arm: 0 <= rear < {mid:g} (the middle) < front <= {self.arm_length_m:g}"
            )
        lo, hi = 2 * self.segment_length_m, 3 * self.segment_length_m
        if not self.support_leg_x_m or not all(lo - 1e-12 <= x <= hi + 1e-12 for x in self.support_leg_x_m):
            problems.append(
                f"support_leg_x_m: {list(self.support_leg_x_m)} must be one or more positions on the "
                f"middle segment, between {lo:g} and {hi:g} m"
            )
        if self.arm_spacing_m <= self.arm_width_m:
            problems.append(
                f"arm_spacing_m: {self.arm_spacing_m:g} must exceed arm_width_m = {self.arm_width_m:g} "
                "(the arms would overlap)"
            )
        if self.leg_radius_m >= 0.5 * self.segment_length_m:
            problems.append(
                f"leg_radius_m: {self.leg_radius_m:g} must be less than half a segment "
                f"({0.5 * self.segment_length_m:g} m)"
            )
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def segment_length_m(self) -> float:
        return self.arm_length_m / self.n_segments

    @property
    def k_joint_N_m_rad(self) -> float:
        """E I / L_seg with I = w t^3 / 12 (4.583e-6 N.m/rad for the paper's values)."""
        if self.joint_stiffness_N_m_rad is not None:
            return self.joint_stiffness_N_m_rad
        inertia = self.arm_width_m * self.arm_thickness_m**3 / 12
        return self.E_Pa * inertia / self.segment_length_m

    @property
    def segment_mass_kg(self) -> float:
        return self.arm_density_kg_m3 * self.segment_length_m * self.arm_width_m * self.arm_thickness_m

    @property
    def rod_mass_kg(self) -> float:
        return self.rod_density_kg_m3 * math.pi * self.rod_radius_m**2 * self.rod_length_m

    @property
    def total_mass_kg(self) -> float:
        return 2 * self.n_segments * self.segment_mass_kg + self.rod_mass_kg

    @property
    def weight_N(self) -> float:
        return self.total_mass_kg * self.gravity_m_s2


@dataclass(frozen=True)
class Leg:
    """A hemispherical leg: its link, contact point in the link frame [mm], kind and side."""

    name: str
    link: str
    local_point_mm: tuple[float, float, float]
    corner: bool
    anterior: bool
    side: str
    clearance_mm: float = 0.0


@dataclass
class RobotLayout:
    """Links, joints and legs of the generated robot (scaled units)."""

    urdf: str
    legs: list[Leg] = field(default_factory=list)
    joint_names: list[str] = field(default_factory=list)  # actuated, in [L_J1..L_J4, R_J1..R_J4] order
    anterior_joints: list[str] = field(default_factory=list)
    rest_height_mm: float = 0.0
    # each joint's origin in its parent link's frame [mm], as the URDF gives it to PyBullet (all rpy 0)
    joint_origins_mm: dict[str, tuple[float, float, float]] = field(default_factory=dict)


def _inertial(mass: float, xyz, ixx: float, iyy: float, izz: float) -> str:
    return (
        f'<inertial><origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}"/><mass value="{mass:.9g}"/>'
        f'<inertia ixx="{ixx:.9g}" iyy="{iyy:.9g}" izz="{izz:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _box_visual(size, xyz, rgba="0.3 0.5 0.9 1") -> str:
    return (
        f'<visual><origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}"/><geometry><box size="{size[0]:.9g} '
        f'{size[1]:.9g} {size[2]:.9g}"/></geometry><material name="m"><color rgba="{rgba}"/></material></visual>'
    )


def _segment_of(x_over_L: float, n_segments: int, attachment: str, anterior: bool) -> int:
    """The segment a leg at x (in segment lengths from the rear end) sits on; on a joint, the one
    towards the body ("inner") or towards the tip ("outer")."""
    if abs(x_over_L - round(x_over_L)) < 1e-9:
        towards_tip = attachment == "outer"
        k = round(x_over_L) - (1 if towards_tip != anterior else 0)
    else:
        k = math.floor(x_over_L)
    return min(max(k, 0), n_segments - 1)


def build_layout(p: RobotParameters) -> RobotLayout:
    """The URDF (scaled units) and the leg table of robot ``p``."""
    mm = 1 / LENGTH_M
    mg = 1 / MASS_KG
    L = p.segment_length_m * mm
    w = p.arm_width_m * mm
    t = p.arm_thickness_m * mm
    half_gap = 0.5 * p.arm_spacing_m * mm
    m_seg = p.segment_mass_kg * mg
    m_rod = p.rod_mass_kg * mg
    r_rod = p.rod_radius_m * mm
    l_rod = p.rod_length_m * mm
    r_leg = p.leg_radius_m * mm
    i_seg = (m_seg / 12 * (w * w + t * t), m_seg / 12 * (L * L + t * t), m_seg / 12 * (L * L + w * w))
    mid = p.n_segments // 2  # the middle segment carries the rod
    x_mid = (mid + 0.5) * L  # body frame origin: rod midpoint, x from the rear end

    tiny = 1e-6  # virtual links: negligible mass, keeps the mass matrix regular
    links = ['<link name="world"/>']
    joints = []
    parent = "world"
    for k, name in enumerate(VIRTUAL_JOINTS):
        child = "body" if k == len(VIRTUAL_JOINTS) - 1 else f"v_{name}"
        kind = "prismatic" if k < 3 else "revolute"
        axis = ["1 0 0", "0 1 0", "0 0 1", "0 0 1", "0 1 0", "1 0 0"][k]
        joints.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="{axis}"/><limit lower="-1e9" upper="1e9" effort="1e30" velocity="1e30"/>'
            '<dynamics damping="0" friction="0"/></joint>'
        )
        if child != "body":
            links.append(f'<link name="{child}">{_inertial(tiny, (0, 0, 0), tiny, tiny, tiny)}</link>')
        parent = child

    # body = rod + both middle segments, one rigid link
    m_body = 2 * m_seg + m_rod
    ixx = 2 * (i_seg[0] + m_seg * half_gap**2) + m_rod * l_rod**2 / 12
    iyy = 2 * i_seg[1] + m_rod * r_rod**2 / 2
    izz = 2 * (i_seg[2] + m_seg * half_gap**2) + m_rod * l_rod**2 / 12
    visuals = "".join(_box_visual((L, w, t), (0, s * half_gap, 0)) for s in (1, -1))
    visuals += (
        f'<visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="{r_rod:.9g}" '
        f'length="{l_rod:.9g}"/></geometry><material name="gold"><color rgba="1 0.8 0 1"/></material></visual>'
    )
    links.append(f'<link name="body">{_inertial(m_body, (0, 0, 0), ixx, iyy, izz)}{visuals}</link>')

    layout = RobotLayout(urdf="")
    layout.joint_origins_mm = {name: (0.0, 0.0, 0.0) for name in VIRTUAL_JOINTS}
    for side, sgn in (("L", 1.0), ("R", -1.0)):
        y = sgn * half_gap
        # rear chain: body -J2-> seg1 -J1-> seg0 ; front chain: body -J3-> seg3 -J4-> seg4.
        # One axis for every joint, -y (to the right), as in a serial chain built rear to front: a
        # positive angle lowers the rear tip at J1, J2 and lifts the front tip at J3, J4. With the
        # paper's tau_sign (+, +, -, -) both tips are pushed down: the arch, with the anterior joints
        # acting downward (docs/modelling-choices.md).
        chain = [
            ("J2", "body", f"{side}_seg1", (-0.5 * L, y, 0), "0 -1 0", -1),
            ("J1", f"{side}_seg1", f"{side}_seg0", (-L, 0, 0), "0 -1 0", -1),
            ("J3", "body", f"{side}_seg3", (0.5 * L, y, 0), "0 -1 0", +1),
            ("J4", f"{side}_seg3", f"{side}_seg4", (L, 0, 0), "0 -1 0", +1),
        ]
        for jname, par, child, xyz, axis, direction in chain:
            com = (direction * 0.5 * L, 0, 0)
            links.append(f'<link name="{child}">{_inertial(m_seg, com, *i_seg)}{_box_visual((L, w, t), com)}</link>')
            joints.append(
                f'<joint name="{side}_{jname}" type="revolute"><parent link="{par}"/><child link="{child}"/>'
                f'<origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}"/><axis xyz="{axis}"/>'
                '<limit lower="-3" upper="3" effort="1e30" velocity="1e30"/>'
                '<dynamics damping="0" friction="0"/></joint>'
            )
            layout.joint_origins_mm[f"{side}_{jname}"] = tuple(float(f"{v:.9g}") for v in xyz)
        # legs: contact points at the bottom of the hemispheres, in their link's frame
        z_leg = -0.5 * t - r_leg
        # the link frames sit at J1 (seg0), J2 (seg1), the rod (body), J3 (seg3), J4 (seg4)
        frame_x = {0: L, 1: 2 * L, 2: x_mid, 3: 3 * L, 4: 4 * L}
        for x_m in p.corner_leg_x_m:
            x = x_m * mm
            anterior = x > x_mid
            k = _segment_of(x / L, p.n_segments, p.corner_leg_attachment, anterior)
            link = "body" if k == mid else f"{side}_seg{k}"
            y_link = y if k == mid else 0.0
            name = f"{side}_corner_front" if anterior else f"{side}_corner_rear"
            layout.legs.append(Leg(name, link, (x - frame_x[k], y_link, z_leg), True, anterior, side))
        for k, x_m in enumerate(p.support_leg_x_m):
            x = x_m * mm
            clearance = p.support_clearance_m * mm
            layout.legs.append(
                Leg(f"{side}_support{k}", "body", (x - x_mid, y, z_leg + clearance), False, x > x_mid, side, clearance)
            )
    layout.joint_names = [f"{s}_{j}" for s in SIDES for j in JOINT_NAMES]
    layout.anterior_joints = [f"{s}_{j}" for s in SIDES for j in ("J3", "J4")]
    layout.urdf = '<?xml version="1.0"?>\n<robot name="hrobot">\n' + "\n".join(links + joints) + "\n</robot>\n"
    layout.rest_height_mm = 0.5 * t + r_leg
    return layout
