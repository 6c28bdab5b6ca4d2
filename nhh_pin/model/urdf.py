"""Design -> URDF tree of the nHH, and the loop closures that make it the real mechanism.

The tree (all lengths in m, angles in rad, base frame at the pivot O, 3-RRR plane ``z = H``):

* three legs ``leg{i}_theta`` (actuated, at ``A_i``) -> ``leg{i}_elbow`` (at ``B_i``); leg 1
  carries the platform through ``leg1_platform`` (at ``C_1``), legs 2 and 3 end in the frames
  ``leg{i}_tip`` at ``C_i``;
* the platform (frame ``platform`` at its centre ``P``, frames ``platform_c2/3`` at ``C_2/3``)
  carries the universal joint ``platform_ux`` / ``platform_uy`` and the ``slider``;
* the serial chain: universal joint ``cor_x`` / ``cor_y`` at the pivot (frame ``cor``), the
  self-rotation ``self_rotation`` about the shaft, the passive ``slide`` that carries the
  ``slider_seat`` along the shaft, and the actuated ``translation`` that carries the ``handle``.

:data:`NHH_CLOSURES` closes the tree: ``leg2_tip``/``leg3_tip`` meet ``platform_c2/3``
(point closures = the cut platform revolute joints of legs 2 and 3) and the ``slider`` is welded
to the ``slider_seat`` (the slider's prismatic pair with the shaft). Joint limits are sized from
the task workspace (see :func:`joint_limits`); they also pin down the working mode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..closed_chain import Closure
from ..kinematics import ACTUATED_JOINTS, TREE_JOINTS, task_grid, tree_solution
from .design import Design
from .inertia import Solid, combine
from .transmission import Transmission

__all__ = ["LIMIT_MARGIN_ANGLE", "LIMIT_MARGIN_LENGTH", "NAMED_FRAMES", "NHH_CLOSURES", "clear_urdf_cache", "generate_urdf",
           "joint_limits",
           "link_solids", "tree_joints", "write_urdf"]

NHH_CLOSURES = (
    Closure("leg2_platform", "point", "leg2_tip", "platform_c2"),
    Closure("leg3_platform", "point", "leg3_tip", "platform_c3"),
    Closure("slider_on_shaft", "weld", "slider", "slider_seat"),
)
#: Frames every generated model has, besides one per link.
NAMED_FRAMES = ("cor", "platform", "handle", "platform_c2", "platform_c3", "leg2_tip", "leg3_tip",
                "slider", "slider_seat")

LIMIT_MARGIN_ANGLE = math.radians(5.0)  # [rad] added to the workspace range of every revolute joint
LIMIT_MARGIN_LENGTH = 0.005  # [m] added to the range of the passive slide

_COLORS = {
    "base": (0.25, 0.25, 0.28, 1.0), "motor": (0.1, 0.1, 0.12, 1.0), "proximal": (0.20, 0.45, 0.80, 1.0),
    "distal": (0.45, 0.70, 0.95, 1.0), "platform": (0.95, 0.55, 0.15, 1.0), "joint": (0.6, 0.6, 0.62, 1.0),
    "shaft": (0.75, 0.75, 0.78, 1.0), "slider": (0.30, 0.70, 0.35, 1.0), "handle": (0.85, 0.15, 0.15, 1.0),
}


def _fmt(x: Any) -> str:
    x = float(x)
    return "0" if abs(x) < 1e-14 else f"{x:.15g}"


def _vec(v: Any) -> str:
    return " ".join(_fmt(x) for x in v)


def _round_out(x: float, direction: int) -> float:
    """``x`` rounded outwards (``direction`` -1: down, +1: up) to an integer, snapping within 1e-9 of one.

    A limit that is exactly a multiple of the rounding step (the cone's 26 deg plus the 5 deg margin
    is 31.0 deg) must not move by a step when the trigonometry that computed it is off by an ulp,
    as it is between numpy releases.
    """
    nearest = round(x)
    if abs(x - nearest) <= 1e-9:
        return float(nearest)
    return float(math.floor(x) if direction < 0 else math.ceil(x))


def joint_limits(design: Design) -> dict[str, tuple[float, float]]:
    """Joint limits [rad or m] covering the task workspace plus a margin.

    Every tree joint is swept over the cone x self-rotation range (72 x 14 x 11 poses); revolute
    ranges grow by 5 deg and are rounded outwards to 0.1 deg, the slide by 5 mm rounded to 1 mm.
    A revolute joint whose range so found exceeds 270 deg (a leg passing near its folded
    singularity whips its base joint around) gets the full turn ``home +- 180 deg`` that the
    analytic model wraps its angles into. The translation's limits are the stroke.
    """
    g = design.geometry
    psi, theta, phi = task_grid(design.workspace, 72, 14, 11)
    sol = tree_solution(g, psi, theta, phi)
    home = tree_solution(g, 0.0, 0.0, 0.0).joints
    limits = {}
    for name in TREE_JOINTS:
        if name == "translation":
            limits[name] = design.stroke_range
            continue
        v = sol.joints[name][sol.valid]
        if name == "slide":
            lo = _round_out((v.min() - LIMIT_MARGIN_LENGTH) * 1000, -1) / 1000
            hi = _round_out((v.max() + LIMIT_MARGIN_LENGTH) * 1000, 1) / 1000
        else:
            lo = math.radians(_round_out(math.degrees(v.min() - LIMIT_MARGIN_ANGLE) * 10, -1) / 10)
            hi = math.radians(_round_out(math.degrees(v.max() + LIMIT_MARGIN_ANGLE) * 10, 1) / 10)
            if hi - lo > math.radians(270.0):
                lo, hi = float(home[name]) - math.pi, float(home[name]) + math.pi
        limits[name] = (lo, hi)
    return limits


def link_solids(design: Design) -> dict[str, list[Solid]]:
    """The solid primitives of every link of the tree, by link name, in the link frames.

    One source of truth for the mass model: the URDF's inertias, visuals and collisions are
    written from these solids, and the vectorised mass model of the synthesis
    (:mod:`nhh_pin.analysis.mass_model`) reads the same ones. Links with massive solids are the
    moving bodies; ``"base"`` carries visuals only (mass 0). The slider is one bored part on the
    shaft: its outer shell rides the platform's universal joint (link ``"slider"``) and its inner
    sleeve the passive slide (link ``"slider_seat"``); the weld closure makes them one rigid
    part, its mass counted once.

    Parameters
    ----------
    design : Design
        The design (its lengths, stroke, mass properties); a synthesis candidate that is not
        checked for reachability works as well.

    Returns
    -------
    dict of str to list of Solid
        The solids of each link [m, kg].
    """
    d, t, w = design.density, design.link_thickness, design.link_width
    c = _COLORS
    s = design.joint_block_size
    T_max = design.stroke_range[1]
    z_top = T_max + 0.5 * design.handle_length + 0.01
    z_bot = design.translation_motor_offset - 0.5 * design.translation_motor_length
    solids: dict[str, list[Solid]] = {}
    for i in (1, 2, 3):
        solids[f"leg{i}_proximal"] = [Solid.of_density("box", (design.L1, w, t), d, xyz=(design.L1 / 2, 0, 0),
                                                       rgba=c["proximal"])]
        solids[f"leg{i}_distal"] = [Solid.of_density("box", (design.L2, w, t), d, xyz=(design.L2 / 2, 0, 1.25 * t),
                                                     rgba=c["distal"])]
    solids["platform_link"] = [Solid.of_density("cylinder", (design.L3, design.platform_thickness), d,
                                                xyz=(design.L3, 0, 2.5 * t), rgba=c["platform"])]
    solids["platform_cross"] = [Solid.of_density("box", (s, s, s), d, rgba=c["joint"])]
    # the slider is one bored part on the shaft (see the docstring), counted once
    sleeve = 0.5 * (design.shaft_radius + design.slider_radius)
    solids["slider"] = [Solid.of_density("tube", (design.slider_radius, sleeve, design.slider_length), d,
                                         rgba=c["slider"])]
    solids["cor_cross"] = [Solid.of_density("box", (s, s, s), d, rgba=c["joint"])]
    solids["shaft_yoke"] = [Solid.of_density("box", (1.5 * s, 1.5 * s, 0.5 * s), d, rgba=c["joint"])]
    solids["shaft"] = [
        Solid.of_density("cylinder", (design.shaft_radius, z_top - z_bot), d, xyz=(0, 0, 0.5 * (z_top + z_bot)),
                         rgba=c["shaft"]),
        Solid("cylinder", (design.translation_motor_radius, design.translation_motor_length),
              xyz=(0, 0, design.translation_motor_offset), mass=design.translation_motor_mass, rgba=c["motor"]),
    ]
    solids["slider_seat"] = [Solid.of_density("tube", (sleeve, design.shaft_radius, design.slider_length), d,
                                              rgba=c["slider"])]
    solids["handle"] = [Solid("cylinder", (design.handle_radius, design.handle_length), mass=design.handle_mass,
                              rgba=c["handle"])]
    # the fixed base: visuals only (motors under the base joints, a frame, the pivot housing)
    A = design.geometry.base_points()
    base = []
    for k in range(3):
        base.append(Solid("cylinder", (0.02, 0.05), xyz=(A[k, 0], A[k, 1], design.H - 0.03), rgba=c["motor"]))
        a0, a1 = A[k], A[(k + 1) % 3]
        mid, vec = 0.5 * (a0 + a1), a1 - a0
        base.append(Solid("box", (float(np.hypot(*vec)), 0.02, 0.01), xyz=(mid[0], mid[1], design.H - 0.06),
                          rpy=(0, 0, math.atan2(vec[1], vec[0])), rgba=c["base"]))
    base.append(Solid("cylinder", (0.012, 0.04), rpy=(0, math.pi / 2, 0), rgba=c["base"]))
    solids["base"] = base
    return solids


def tree_joints(design: Design, limits: Mapping[str, tuple[float, float]] | None = None) -> list[dict[str, Any]]:
    """The joints of the URDF tree, parents before children.

    Each joint is a dict with ``name``, ``type`` (``"revolute"``, ``"prismatic"`` or
    ``"fixed"``), ``parent`` and ``child`` link names, the origin ``xyz`` [m] and ``rpy`` [rad] in
    the parent link frame, the unit ``axis`` in the joint frame, ``limit`` (``(lower, upper)``
    [rad or m] from ``limits``, None when not given), ``effort`` [N m or N] (the motors' peak
    through the capstans for the actuated joints, 0 otherwise) and ``velocity``. The URDF
    generator writes these, and the synthesis' vectorised mass model walks them.

    Parameters
    ----------
    design : Design
        The design (as for :func:`link_solids`).
    limits : mapping of str to (float, float), optional
        Joint limits by name (:func:`joint_limits`); the kinematic structure does not depend on them.
    """
    limits = {} if limits is None else limits
    A = design.geometry.base_points()
    H = design.H
    alpha1 = design.platform_angles[0]
    peak = Transmission.from_design(design).peak_joint_efforts
    rev_effort, lin_effort = float(peak[0]), float(peak[3])

    def j(name: str, kind: str, parent: str, child: str, xyz: Any = (0, 0, 0), rpy: Any = (0, 0, 0),
          axis: Any = (0, 0, 1)) -> dict[str, Any]:
        effort = 0.0
        if name in ACTUATED_JOINTS:
            effort = lin_effort if kind == "prismatic" else rev_effort
        return dict(name=name, type=kind, parent=parent, child=child, xyz=xyz, rpy=rpy, axis=axis,
                    limit=limits.get(name), effort=effort, velocity=2.0 if kind == "prismatic" else 20.0)

    joints = [j("cor_frame", "fixed", "base", "cor")]
    for i in (1, 2, 3):
        joints.append(j(f"leg{i}_theta", "revolute", "base", f"leg{i}_proximal", xyz=(A[i - 1, 0], A[i - 1, 1], H)))
        joints.append(j(f"leg{i}_elbow", "revolute", f"leg{i}_proximal", f"leg{i}_distal", xyz=(design.L1, 0, 0)))
        if i == 1:
            joints.append(j("leg1_platform", "revolute", "leg1_distal", "platform_link", xyz=(design.L2, 0, 0)))
            joints.append(j("platform_frame", "fixed", "platform_link", "platform", xyz=(design.L3, 0, 0),
                            rpy=(0, 0, -(alpha1 + math.pi))))
            for k in (2, 3):
                ang = design.platform_angles[k - 1]
                joints.append(j(f"platform_c{k}_frame", "fixed", "platform", f"platform_c{k}",
                                xyz=(design.L3 * math.cos(ang), design.L3 * math.sin(ang), 0)))
            joints.append(j("platform_ux", "revolute", "platform", "platform_cross", axis=(1, 0, 0)))
            joints.append(j("platform_uy", "revolute", "platform_cross", "slider", axis=(0, 1, 0)))
        else:
            joints.append(j(f"leg{i}_tip_frame", "fixed", f"leg{i}_distal", f"leg{i}_tip", xyz=(design.L2, 0, 0)))
    joints += [
        j("cor_x", "revolute", "base", "cor_cross", axis=(1, 0, 0)),
        j("cor_y", "revolute", "cor_cross", "shaft_yoke", axis=(0, 1, 0)),
        j("self_rotation", "revolute", "shaft_yoke", "shaft"),
        j("slide", "prismatic", "shaft", "slider_seat"),
        j("translation", "prismatic", "shaft", "handle"),
    ]
    return joints


def _link_xml(name: str, solids: list[Solid] | None, with_inertial: bool) -> list[str]:
    if not solids:
        return [f'  <link name="{name}"/>']
    out = [f'  <link name="{name}">']
    if with_inertial:
        m, com, I = combine(solids)
        out += ["    <inertial>", f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>', f'      <mass value="{_fmt(m)}"/>',
                f'      <inertia ixx="{_fmt(I[0, 0])}" ixy="{_fmt(I[0, 1])}" ixz="{_fmt(I[0, 2])}" '
                f'iyy="{_fmt(I[1, 1])}" iyz="{_fmt(I[1, 2])}" izz="{_fmt(I[2, 2])}"/>', "    </inertial>"]
    for k, s in enumerate(solids):
        geom = (f'<box size="{_vec(s.size)}"/>' if s.shape == "box"  # a tube is drawn as its outer cylinder
                else f'<cylinder radius="{_fmt(s.size[0])}" length="{_fmt(s.size[-1])}"/>')
        origin = f'<origin xyz="{_vec(s.xyz)}" rpy="{_vec(s.rpy)}"/>'
        out += [f'    <visual name="{name}_{k}">', f"      {origin}", f"      <geometry>{geom}</geometry>",
                f'      <material name="{name}_{k}_color"><color rgba="{_vec(s.rgba)}"/></material>',
                "    </visual>",
                "    <collision>", f"      {origin}", f"      <geometry>{geom}</geometry>", "    </collision>"]
    out.append("  </link>")
    return out


def generate_urdf(design: Design | None = None) -> str:
    """URDF text of the nHH tree for ``design`` (default: :meth:`Design.paper`).

    A pure function of the (frozen) design, memoised: generating it sweeps the task workspace.
    """
    return _generate_urdf(design or Design.paper())


def clear_urdf_cache() -> None:
    """Forget the memoised URDF texts of :func:`generate_urdf` (part of :func:`nhh_pin.clear_caches`)."""
    _generate_urdf.cache_clear()


@lru_cache(maxsize=16)
def _generate_urdf(design: Design) -> str:
    limits = joint_limits(design)
    solids = link_solids(design)
    joints = tree_joints(design, limits)
    L = design.design_vector * 1000
    lines = ['<?xml version="1.0"?>',
             "<!-- Generated by nhh_pin.model.urdf.generate_urdf: do not edit by hand. SI units (m, kg, rad). -->",
             f"<!-- design L = [L1, L2, L3, a, H] = {np.round(L, 3).tolist()} mm, a read as the base "
             f"{design.base_convention} -->",
             "<!-- Loop closures (nhh_pin.model.urdf.NHH_CLOSURES), not expressible in URDF:",
             *[f"     {c.name}: {c.kind} {c.frame_a} == {c.frame_b}" for c in NHH_CLOSURES],
             "-->",
             '<robot name="nhh">']
    links = ["base"] + [jt["child"] for jt in joints]
    for name in links:
        lines += _link_xml(name, solids.get(name), with_inertial=name != "base")
    for jt in joints:
        lines.append(f'  <joint name="{jt["name"]}" type="{jt["type"]}">')
        lines.append(f'    <parent link="{jt["parent"]}"/>')
        lines.append(f'    <child link="{jt["child"]}"/>')
        lines.append(f'    <origin xyz="{_vec(jt["xyz"])}" rpy="{_vec(jt["rpy"])}"/>')
        if jt["type"] != "fixed":
            lo, hi = jt["limit"]
            lines.append(f'    <axis xyz="{_vec(jt["axis"])}"/>')
            lines.append(f'    <limit lower="{_fmt(lo)}" upper="{_fmt(hi)}" effort="{_fmt(jt["effort"])}" '
                         f'velocity="{_fmt(jt["velocity"])}"/>')
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(path: str | Path, design: Design | None = None) -> Path:
    """Write :func:`generate_urdf` to ``path`` and return it."""
    p = Path(path)
    p.write_text(generate_urdf(design))
    return p
